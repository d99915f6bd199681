"""Shared fixtures of the clamp_reference tests."""
import pytest

from clamp_plant.spec import MachineSpec
from clamp_reference.profile import MachineLimits, ProfileParams

from reference_helpers import follow_ideally


@pytest.fixture(scope='session')
def spec():
    return MachineSpec.load()


@pytest.fixture(scope='session')
def limits(spec):
    return MachineLimits.from_spec(spec)


@pytest.fixture(scope='session')
def stock(limits):
    return ProfileParams(limits=limits)


@pytest.fixture(scope='session')
def ideal_cycle(stock):
    return follow_ideally(stock, 'cycle', stock.q_open)
