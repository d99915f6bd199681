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
    base = tmp_path_factory.mktemp('colcon')
    proc = subprocess.run([str(colcon), 'build', '--base-paths', str(root / 'src'), '--build-base',
                           str(base / 'build'), '--install-base', str(base / 'install')],
                          cwd=base, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return base / 'install'
