"""Test layout: tests/ mirrors src/bullseye/ one folder per stage; shared writers of
foreign snapshot files live in tests/_writers.py, importable from every folder."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
