# generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
cmake_minimum_required(VERSION 3.8)
project(clamp_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PlantAnalog.msg"
  "msg/PlantForces.msg"
  "msg/MeasurementTelegram.msg"
  "msg/ValveTelegram.msg"
  "msg/RackCounters.msg"
  "msg/CommandTelegram.msg"
  "msg/Setpoint.msg"
  "msg/NodeTiming.msg"
  "msg/SupervisorEvent.msg"
  DEPENDENCIES std_msgs
)

# The PyPI wheels of the ROS packages export the Python and NumPy include directories of the machine they were
# built on (/opt/python/cpXY-cpXY/...), which CMake refuses as missing paths: their imported targets get this
# Python's headers instead (nothing changes for packages built from source)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
get_directory_property(_imported IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  get_target_property(_include ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_include AND "${_include}" MATCHES "/opt/python/cp[0-9]+-cp[0-9]+/")
    list(FILTER _include EXCLUDE REGEX "^/opt/python/cp[0-9]+-cp[0-9]+/")
    list(APPEND _include ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_include}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
