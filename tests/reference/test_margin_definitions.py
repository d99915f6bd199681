"""The one margin definition of every tuning (clamp_reference.margins.MarginDefinition) and its named variants."""
import math

import pytest

from clamp_plant.spec import MachineSpec
from clamp_reference.errors import MarginError
from clamp_reference.margins import MARGIN_DEFINITIONS, ZONES, margin_definition


def test_variants_are_named_and_the_closing_targets_are_the_machine_specs():
    raw = MachineSpec.load().raw['profile']['safety_margins_m']
    for d in MARGIN_DEFINITIONS.values():           # section 4.8's 30 / 20 mm, the spec's safety margins
        assert d.target('mold_protection') == raw['mold_protection']
        assert d.target('die_kiss') == raw['die_kiss']
    assert margin_definition('thesis').target('opening') == 0.045     # 4.8.2: "45 mm too early"
    assert margin_definition('thesis').robust is False and margin_definition('project').robust is True
    with pytest.raises(MarginError, match='choose one of'):
        margin_definition('lenient')


def test_shortfalls_judge_margins_against_target_less_tolerance():
    d = margin_definition('project')
    assert d.shortfalls({'mold_protection': 0.0281, 'die_kiss': 0.020}) == {}
    assert d.shortfalls({'mold_protection': 0.0279, 'die_kiss': 0.021}) == {'mold_protection': 0.0279}
    bad = d.shortfalls({'die_kiss': math.nan, 'opening': 0.05})
    assert list(bad) == ['die_kiss']
    # recorded targets (a tuned file's) are used when given
    assert d.shortfalls({'die_kiss': 0.030}, {'die_kiss': 0.040}) == {'die_kiss': 0.030}


def test_with_targets_and_bad_definitions():
    d = margin_definition('project').with_targets(opening=0.045)
    assert d.target('opening') == 0.045 and d.name == 'project' and set(dict(d.targets_m)) == set(ZONES)
    with pytest.raises(MarginError, match='unknown zone'):
        d.with_targets(clamp=0.01)
    with pytest.raises(MarginError, match='must be > 0'):
        d.with_targets(die_kiss=-0.01)
    assert d.opening_limit_mps(0.2) == pytest.approx(0.3)
