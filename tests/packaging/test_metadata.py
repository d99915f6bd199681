"""Every package declares what its sources import: ROS packages as package.xml exec_depend, PyPI packages in
setup.py install_requires (so `ros2 run` from a colcon install and a pip install both find them)."""
from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').exists())
ROS_MODULES = {'rclpy', 'std_msgs', 'sensor_msgs', 'rosgraph_msgs', 'builtin_interfaces', 'rcl_interfaces',
               'diagnostic_msgs'}
PYPI_NAME = {'yaml': 'pyyaml', 'numpy': 'numpy', 'scipy': 'scipy', 'rosbags': 'rosbags', 'matplotlib': 'matplotlib',
             'setuptools': 'setuptools'}
# optional accelerations imported under a guard (rosbags' own dependencies for compressed bags)
RUNTIME_OF_A_DEPENDENCY = {'lz4': 'rosbags', 'backports': 'rosbags'}


def _imported_top_modules(pkg: str) -> set[str]:
    mods = set()
    for path in (SRC / pkg / pkg).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                mods.update(a.name.split('.')[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                mods.add(node.module.split('.')[0])
    return mods


@pytest.mark.parametrize('pkg', PACKAGES)
def test_every_imported_package_is_declared(pkg):
    xml = (SRC / pkg / 'package.xml').read_text()
    exec_depends = set(re.findall(r'<exec_depend>([^<]+)</exec_depend>', xml))
    setup = (SRC / pkg / 'setup.py').read_text()
    requires = set(re.findall(r"'([A-Za-z0-9_.-]+)'", re.search(r'install_requires=\[([^\]]*)\]', setup).group(1)))
    missing = []
    for mod in sorted(_imported_top_modules(pkg)):
        if mod in sys.stdlib_module_names or mod == '__future__' or mod == pkg:
            continue
        if mod.startswith('clamp_') or mod in ROS_MODULES:
            if mod not in exec_depends:
                missing.append(f'{mod} (package.xml exec_depend)')
        elif mod in RUNTIME_OF_A_DEPENDENCY:
            if RUNTIME_OF_A_DEPENDENCY[mod] not in requires:
                missing.append(f'{RUNTIME_OF_A_DEPENDENCY[mod]} (setup.py install_requires, for {mod})')
        elif PYPI_NAME.get(mod, mod) not in requires:
            missing.append(f'{PYPI_NAME.get(mod, mod)} (setup.py install_requires)')
    assert not missing, f'{pkg} imports but does not declare: {", ".join(missing)}'
