"""Shared test set-up: tests/ goes on PYTHONPATH, so sweep subprocesses and their worker
processes (loky, Dask) can import the stand-in runners of ``sweep_runners.py``."""

import os
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(TESTS), os.environ.get("PYTHONPATH", "")) if p)
