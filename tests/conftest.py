"""Fixtures shared by the test packages."""
import pytest


@pytest.fixture
def ros():
    """rclpy initialised for one test (nodes built in-process, no executor spinning)."""
    rclpy = pytest.importorskip('rclpy')
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()
