"""src/clamp_interfaces is what scripts/gen_interfaces.py makes of the topic table today (one place names every
field), and the built package is the one the venv loads: each message class has exactly the table's fields."""
import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_generated_interfaces_are_current():
    gen = runpy.run_path(str(ROOT / 'scripts' / 'gen_interfaces.py'))
    assert gen['stale']() == [], 'src/clamp_interfaces is stale: run .venv/bin/python scripts/gen_interfaces.py'


def test_the_built_messages_have_the_fields_of_the_table():
    from clamp_io import messages, topics
    from clamp_io.endpoints import message_class
    for topic in topics.INTERFACE_TOPICS:
        cls = message_class(topic.msg_type)
        built = cls.get_fields_and_field_types()
        idl = {'float64': 'double', 'float64[]': 'sequence<double>', 'int64': 'int64', 'string': 'string'}
        expected = {'header': 'std_msgs/Header'} | {name: idl[kind] for kind, name in messages.fields(topic)}
        assert built == expected, \
            f'{topic.msg_type}: the built package is stale (bash scripts/setup.sh rebuilds it)'
