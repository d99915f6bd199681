"""A colcon install of the project's packages, built once per test session (what `colcon build` gives a user)."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.exists(), 'colcon is not installed in the venv (scripts/setup.sh installs it)'
    base = tmp_path_factory.mktemp('colcon')
    proc = subprocess.run([str(colcon), 'build', '--base-paths', str(ROOT / 'src'), '--build-base',
                           str(base / 'build'), '--install-base', str(base / 'install')],
                          cwd=base, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return base / 'install'
