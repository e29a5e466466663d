"""Make the tests (and the lesson kernels they start) use this tree's vislam_lib."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
