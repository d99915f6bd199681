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


def cut_recording(dst: Path, rec: str, n: int, src: Path = MEASUREMENTS) -> str:
    """The first n rows of recording `rec` (from `src`) written to `dst` with a consistent sidecar (n_samples n): a
    short validate run for the tests. Returns the CSV's path."""
    import json
    lines = (src / f'{rec}.csv').read_text().splitlines()[:n + 1]
    (dst / f'{rec}.csv').write_text('\n'.join(lines) + '\n')
    side = json.loads((src / f'{rec}.json').read_text())
    side['n_samples'] = n
    (dst / f'{rec}.json').write_text(json.dumps(side))
    return str(dst / f'{rec}.csv')
