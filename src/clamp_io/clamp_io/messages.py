"""The clamp_interfaces message definitions (.msg text), made from THE topic table (clamp_io.topics).

The table names every field once; `scripts/gen_interfaces.py` writes these texts to src/clamp_interfaces/msg/ (a
test checks the files are current), and the bag writer registers the same texts with rosbags, so a bag stores the
definitions its messages were written with. A row message (`Topic.is_row`) is std_msgs/Header, then the topic's
fields in table order as float64, then its `tail` (float64[]) if it has one; the event message has typed fields.
Pure: no rclpy.
"""
from __future__ import annotations

import textwrap

from clamp_io import topics
from clamp_io.errors import TopicError

GENERATED_BY = 'scripts/gen_interfaces.py'
HEADER_COMMENT = ('header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to '
                  '(0 when the tick is not a finite number >= 0); frame_id empty')


def message_name(topic: topics.Topic) -> str:
    """The message's name (the part after clamp_interfaces/msg/)."""
    if topic.msg_type.split('/')[0] != topics.INTERFACES_PACKAGE:
        raise TopicError(f'{topic.name}: {topic.msg_type} is not a {topics.INTERFACES_PACKAGE} message')
    return topic.msg_type.split('/')[-1]


def _comment(text: str) -> list[str]:
    return ['# ' + line for line in textwrap.wrap(text, 110)]


def fields(topic: topics.Topic) -> list[tuple[str, str]]:
    """(ROS type, name) of every field after the header, in order."""
    types = topic.field_types or ('float64',) * len(topic.fields)
    if len(types) != len(topic.fields):
        raise TopicError(f'{topic.name}: {len(topic.fields)} fields, {len(types)} field types')
    out = list(zip(types, topic.fields))
    if topic.tail:
        out.append(('float64[]', topic.tail))
    return out


def definition(topic: topics.Topic) -> str:
    """The .msg text of a topic's message."""
    message_name(topic)
    lines = [f'# {topic.name}: generated from clamp_io.topics by {GENERATED_BY} (edit the table, not this file)',
             *_comment(topic.description), *_comment(HEADER_COMMENT), 'std_msgs/Header header']
    lines += [f'{kind} {name}' for kind, name in fields(topic)]
    return '\n'.join(lines) + '\n'


def definitions() -> dict[str, str]:
    """{full type name: .msg text} of every clamp_interfaces message, in table order."""
    return {t.msg_type: definition(t) for t in topics.INTERFACE_TOPICS}


def cmake_lists() -> str:
    """src/clamp_interfaces/CMakeLists.txt: the rosidl build of those messages."""
    msgs = '\n'.join(f'  "msg/{message_name(t)}.msg"' for t in topics.INTERFACE_TOPICS)
    return f"""# generated from clamp_io.topics by {GENERATED_BY} (edit the table, not this file)
cmake_minimum_required(VERSION 3.8)
project({topics.INTERFACES_PACKAGE})

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${{PROJECT_NAME}}
{msgs}
  DEPENDENCIES std_msgs
)

# The PyPI wheels of the ROS packages export the Python and NumPy include directories of the machine they were
# built on (/opt/python/cpXY-cpXY/...), which CMake refuses as missing paths: their imported targets get this
# Python's headers instead (nothing changes for packages built from source)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
get_directory_property(_imported IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  get_target_property(_include ${{_target}} INTERFACE_INCLUDE_DIRECTORIES)
  if(_include AND "${{_include}}" MATCHES "/opt/python/cp[0-9]+-cp[0-9]+/")
    list(FILTER _include EXCLUDE REGEX "^/opt/python/cp[0-9]+-cp[0-9]+/")
    list(APPEND _include ${{Python3_INCLUDE_DIRS}} ${{Python3_NumPy_INCLUDE_DIRS}})
    set_target_properties(${{_target}} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${{_include}}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
"""
