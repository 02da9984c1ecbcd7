"""modescope server: FastAPI app, observer workers, alarms, websocket fan-out."""

__all__: list[str] = []
