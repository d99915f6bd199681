<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>clamp_harness</name>
  <version>0.1.0</version>
  <description>In-process loop, ROS 2 launcher, bags, playback, tuning and the clamp CLI</description>
  <maintainer email="clamp-emulator@example.com">clamp emulator team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>clamp_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>clamp_io</exec_depend>
  <exec_depend>clamp_plant</exec_depend>
  <exec_depend>clamp_reference</exec_depend>
  <exec_depend>clamp_controller</exec_depend>
  <exec_depend>clamp_analysis</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <!-- rosbags (MCAP bags) and matplotlib (plots) come from PyPI: see setup.py install_requires -->
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
