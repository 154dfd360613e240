# pytest only (tests/upy_runner.py puts firmware/ on sys.path itself): the master's package importable under CPython.
# pyproject.toml's package-dir maps slave and common into the editable install, not yet master.
import sys
from pathlib import Path

try:
    import master  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "firmware"))
