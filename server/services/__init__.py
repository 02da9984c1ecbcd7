"""Services: no fastapi here. Model store, sessions, worker, alarms, fan-out."""
