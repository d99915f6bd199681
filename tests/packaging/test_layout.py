"""Issue 3, must-show 3: after `colcon build`, install/<pkg>/lib/<pkg>/ holds each node's executable and
running it starts the node (what `ros2 run` does); the pip install carries the same ament layout."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NODES = {'clamp_io': 'io_rack', 'clamp_plant': 'plant', 'clamp_reference': 'reference',
         'clamp_controller': 'controller'}
# a bad parameter per node: the node starts, reads its parameters and refuses with exit code 2
BAD = {'clamp_io': 'adc_bits:=30', 'clamp_plant': 'mold_mass_kg:=-1.0', 'clamp_reference': 'v_fast:=-1.0',
       'clamp_controller': 'u_max_v:=50.0'}


def ros2_run(prefixes, pkg, exe):
    """The executable `ros2 run pkg exe` resolves: AMENT_PREFIX_PATH/share/ament_index/.../packages/pkg."""
    for prefix in prefixes:
        if (Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg).exists():
            path = Path(prefix) / 'lib' / pkg / exe
            if path.exists() and os.access(path, os.X_OK):
                return path
    return None


def _start_refuses(exe: Path, pkg: str, env=None):
    proc = subprocess.run([str(exe), '--ros-args', '-p', BAD[pkg]], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-500:], proc.stderr[-500:])
    assert BAD[pkg].split(':=')[0] in proc.stdout + proc.stderr


def test_colcon_layout_and_run(colcon_install):
    prefixes = [colcon_install / pkg for pkg in NODES]
    for pkg, exe in NODES.items():
        path = ros2_run(prefixes, pkg, exe)
        assert path is not None, f'{pkg}/{exe} not found as ros2 run would'
        assert (colcon_install / pkg / 'share' / pkg / 'package.xml').exists()
    path = ros2_run(prefixes, 'clamp_plant', 'plant')
    env = dict(os.environ)        # what `source install/setup.bash` sets up for the packages
    sites = [str(p) for pkg in prefixes for p in pkg.glob('lib/python*/site-packages')]
    env['PYTHONPATH'] = os.pathsep.join(sites + [env.get('PYTHONPATH', '')])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(str(p) for p in prefixes)
    _start_refuses(path, 'clamp_plant', env)


def test_pip_install_carries_ament_layout(tmp_path):
    prefix = tmp_path / 'prefix'
    source = shutil.copytree(ROOT / 'src' / 'clamp_io', tmp_path / 'clamp_io')   # no build/ left in the tree
    proc = subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '--no-deps', '--no-build-isolation', '--ignore-installed',
                           '--prefix', str(prefix), str(source)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    path = ros2_run([prefix], 'clamp_io', 'io_rack')
    assert path is not None
    env = dict(os.environ)
    site = next(prefix.glob('lib/python*/site-packages'))
    env['PYTHONPATH'] = f'{site}{os.pathsep}{env.get("PYTHONPATH", "")}'
    # the launcher's `#!/usr/bin/env python3` is the environment's python, as after `source .venv/bin/activate`
    env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
    _start_refuses(path, 'clamp_io', env)
    shutil.rmtree(prefix)
