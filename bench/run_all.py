"""Run every benchmark in bench/ one after the other (``make bench``).

Each benchmark prints its own table of ratios against its named anchors, measured side by
side in one run. Benchmarks are run by hand, never by the test suite: the machines are shared.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ORDER = ["identify.py", "observer.py", "recordings.py", "server.py"]


def main() -> int:
    failed = []
    for name in ORDER:
        path = HERE / name
        if not path.exists():
            continue
        print(f"\n===== bench/{name} =====", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, str(path), *sys.argv[1:]])
        print(f"----- bench/{name}: exit {rc} in {time.perf_counter() - t0:.1f} s", flush=True)
        if rc:
            failed.append(name)
    if failed:
        print("failed:", ", ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
