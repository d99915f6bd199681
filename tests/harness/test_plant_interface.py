"""A plant written here, attached to the in-process loop through the plant interface only
(`clamp_plant.interface`): the loop steps it with the rack's valve voltages, the recording carries its samples,
and the controller closes the loop around it."""
from __future__ import annotations

import math

import pytest

from clamp_harness.loop import run_in_process
from clamp_harness.scenarios import RunOptions
from clamp_io import topics
from clamp_plant.errors import PlantError
from clamp_plant.interface import SteppedPlant, check_plant
from clamp_plant.plant import PlantOutput

_NAN = math.nan


class VelocitySourcePlant:
    """A crosshead whose speed follows the valve as a flow valve's would (v -> -v_full u / 10 V, first-order lag
    tau), with an end stop at q = 0: a machine that is not the project's plant model."""

    def __init__(self, q0_m: float, v_full_mps: float = 0.5, tau_s: float = 0.03, dt_s: float = 1e-3):
        self.dt_s = dt_s
        self.q, self.v = q0_m, 0.0
        self.v_full, self.tau = v_full_mps, tau_s
        self.t_s = 0.0
        self.applied = []               # (valve_v, differential_on) of every step, in order
        self.output = self._output(0.0)

    def _output(self, valve_v: float) -> PlantOutput:
        return PlantOutput(self.t_s, self.q, self.v, 0.0, 0.8 * self.q, 0.8 * self.q, 0.8 * self.v, 1.0e4 * valve_v,
                           0.0, 0.0, 0.0, _NAN, _NAN, valve_v, 0.0, 0.0, 0.0, 0.0, False)

    def step(self, valve_v: float, differential_on: bool = False) -> PlantOutput:
        self.applied.append((valve_v, differential_on))
        u = max(-10.0, min(10.0, valve_v))
        target = -self.v_full * u / 10.0
        alpha = self.dt_s / self.tau
        self.v += alpha * (target - self.v)
        self.q = max(0.0, self.q + self.v * self.dt_s)
        if self.q == 0.0 and self.v < 0.0:
            self.v = 0.0
        self.t_s += self.dt_s
        self.output = self._output(valve_v)
        return self.output


def test_a_foreign_plant_is_stepped_with_the_racks_valve_and_recorded_as_it_answered():
    q0 = 1.62
    plant = VelocitySourcePlant(q0)
    assert isinstance(plant, SteppedPlant)
    result = run_in_process('closing', RunOptions(max_duration_s=1.5), plant=plant)
    rows = result.recording.rows
    assert result.ticks == 1500 and result.failure is not None and 'did not finish' in result.failure
    # the valve the plant got at tick k is V_k as the rack published it on /io/valve
    i_v = topics.VALVE_FIELDS.index('valve_v')
    valve = [r[i_v] for _, r in rows[topics.IO_VALVE.name]]
    assert len(plant.applied) == len(valve) == 1500
    assert [a[0] for a in plant.applied] == valve
    # /plant/analog tick k+1 holds the position the plant answered step k with
    i_q = topics.ANALOG_FIELDS.index('crosshead_position_m')
    analog = [r[i_q] for _, r in rows[topics.PLANT_ANALOG.name]]
    assert analog[0] == q0
    assert len(analog) == 1501
    # the controller closed the loop around it: the crosshead moved towards the mold with closing commands
    assert plant.q < q0 - 0.2
    assert max(valve) > 0.5


def test_an_object_without_the_interface_is_refused_naming_what_it_lacks():
    class NoStep:
        dt_s = 1e-3
    with pytest.raises(PlantError, match='no step'):
        check_plant(NoStep(), 1e-3)
    slow = VelocitySourcePlant(1.0, dt_s=2e-3)
    with pytest.raises(PlantError, match='dt_s is 0.002 s, the loop runs at 0.001 s'):
        check_plant(slow, 1e-3)

    class Bare(VelocitySourcePlant):
        def _output(self, valve_v):
            return object()
    with pytest.raises(PlantError, match='lacks crosshead_position_m'):
        check_plant(Bare(1.0), 1e-3)
    with pytest.raises(PlantError, match='plant interface'):
        run_in_process('closing', RunOptions(max_duration_s=0.01), plant=NoStep())
