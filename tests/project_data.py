"""Where the tests find the project's data (one place): the development recordings shipped under data/."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MEASUREMENTS = ROOT / 'data' / 'measurements'      # a copy of the shared development recordings M01-M05
