#!/usr/bin/env python3
"""Publish /controller/command the way the controller node does (clamp_io.endpoints.row_publisher: pre-serialized
clamp_interfaces/msg/CommandTelegram) for `ros2 topic echo` to show, 40 s (reports/ros2_run/ros2cli_interfaces.txt says how it was used)."""
import time
import rclpy
from clamp_io import endpoints, topics
rclpy.init()
node = rclpy.create_node('controller')
pub = endpoints.row_publisher(node, topics.CONTROLLER_COMMAND)
t_end = time.monotonic() + 40
k = 2196
while time.monotonic() < t_end:
    pub.publish([float(k), float(k), -1.25, 0.0, -0.2279, -0.31, -0.94, -0.24, 0.0])
    k += 1
    rclpy.spin_once(node, timeout_sec=0.01)
node.destroy_node()
rclpy.shutdown()
