"""Where the tests find the project's data (one place): the development recordings shipped under data/."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MEASUREMENTS = ROOT / 'data' / 'measurements'      # a copy of the shared development recordings M01-M05


def load_benchmark(name: str):
    """The module benchmarks/<name>.py, imported as the benchmarks import each other (their folder on sys.path)."""
    import importlib.util
    import sys
    if str(ROOT / 'benchmarks') not in sys.path:
        sys.path.insert(0, str(ROOT / 'benchmarks'))
    spec = importlib.util.spec_from_file_location(name, ROOT / 'benchmarks' / f'{name}.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
