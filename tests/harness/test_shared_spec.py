"""The in-process run parses the machine spec once when every core names the same file (loop.shared_spec)."""
from clamp_harness.loop import shared_spec
from clamp_harness.scenarios import RunOptions, node_values
from clamp_plant.spec import MachineSpec, default_spec_path


def test_one_spec_for_cores_that_name_the_same_file_and_none_when_they_differ(tmp_path):
    values = node_values('closing', RunOptions(), 0.5)
    spec = shared_spec(values)
    assert isinstance(spec, MachineSpec) and spec == MachineSpec.load()
    other = tmp_path / 'copy.yaml'
    other.write_text(default_spec_path().read_text())
    values['controller'] = {**values['controller'], 'machine_spec': str(other)}
    assert shared_spec(values) is None
