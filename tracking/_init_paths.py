"""Puts the repository root on ``sys.path`` so that ``tracking/*.py`` run from any folder can import ``lib``."""
import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parents[1])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
