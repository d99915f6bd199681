"""Fixtures shared by the test packages."""
import pytest


@pytest.fixture
def ros():
    """rclpy initialised for one test (nodes built in-process, no executor spinning)."""
    import rclpy
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    """A colcon install of the project's packages, built once per session (what `colcon build` gives a user)."""
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.exists(), 'colcon is not installed in the venv (scripts/setup.sh installs it)'
    import os
    base = tmp_path_factory.mktemp('colcon')
    # what docs/install.md tells a user of the venv: ament_cmake, rosidl and the message packages are the venv's
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix,
               PATH=f'{Path(sys.executable).parent}{os.pathsep}{os.environ.get("PATH", "")}')
    proc = subprocess.run([str(colcon), 'build', '--base-paths', str(root / 'src'), '--build-base',
                           str(base / 'build'), '--install-base', str(base / 'install')],
                          cwd=base, capture_output=True, text=True, timeout=900, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return base / 'install'
