"""The compiled 1 kHz modules (scripts/build_ext.py) change the speed, never a sample: a cycle run with them
and the same cycle with CLAMP_PURE_PYTHON=1 (every module from its .py) record identical bags."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import clamp_plant
from clamp_io.compiled import MANIFEST, PURE_ENV, stale_builds

PLANT_DIR = Path(clamp_plant.__file__).parent
# the set-up compiles (and fails when a module does not): a missing build is a failure here, except when the
# pure-Python build was asked for
needs_build = pytest.mark.skipif(os.environ.get(PURE_ENV) == '1', reason=f'{PURE_ENV}=1: the pure-Python build')


def _run(args, pure: bool):
    env = {k: v for k, v in os.environ.items() if k != PURE_ENV}
    if pure:
        env[PURE_ENV] = '1'
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, timeout=300)


def _plant_module_file(pure: bool) -> str:
    out = _run(['-c', 'import clamp_plant.plant as m; print(m.__file__)'], pure)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@needs_build
def test_the_build_is_fresh_and_imported():
    assert stale_builds(PLANT_DIR) == {}
    assert _plant_module_file(pure=False).endswith('.so')
    assert _plant_module_file(pure=True).endswith('plant.py')


@needs_build
def test_compiled_and_pure_python_cycles_are_identical(tmp_path):
    bags = {}
    for pure in (False, True):
        bag = tmp_path / ('pure' if pure else 'compiled')
        out = _run(['-m', 'clamp_harness.cli', 'simulate', 'cycle', '--bag', str(bag), '--json'], pure)
        assert out.returncode == 0, out.stderr
        bags[pure] = bag
    out = _run(['-m', 'clamp_harness.cli', 'compare', str(bags[False]), str(bags[True]), '--json'], pure=True)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report['identical'] is True, report
