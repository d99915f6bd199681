"""Every value of a loop topic has a name in bags, compare and export: the controller's diagnostic terms come
from the topic table (clamp_io.topics.COMMAND_DIAGNOSTIC_FIELDS), not as data_4 ... data_8."""
from clamp_harness.bags import compare_bags
from clamp_harness.loop import simulate
from clamp_harness.scenarios import RunOptions
from clamp_io import topics


def test_compare_names_every_command_value(tmp_path):
    bag = tmp_path / 'short'
    simulate('closing', RunOptions(max_duration_s=0.05), bag=bag)
    keys = {k for k in compare_bags(bag, bag)['signals'] if k.startswith('/controller/command/')}
    assert keys == {f'/controller/command/{f}' for f in topics.COMMAND_FIELDS + topics.COMMAND_DIAGNOSTIC_FIELDS}
    assert not any('/data_' in k for k in compare_bags(bag, bag)['signals'])
