"""The profile's plateaus planned from the model (issue 13: "where the pump, not the valve, limits the flow, say so and
plan the profile with it"; clamp_controller.flowvalve_plan, applied by clamp_harness.scenarios.node_values).

The criteria: a weaker valve plans a lower plateau; the planned speed never needs more than the plan's valve fraction
at any position of its plateau (checked with the loop analysis's own steady-motion solve, which solves for the spool
at a given speed: not the plan's bisection); the plan is tight where it lowers (2 % more needs more valve somewhere);
a run says what it planned; on the split-A twin at 15 t the fast plateau is tracked without the valve at its stop."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from clamp_controller.flowvalve_plan import PLAN_VALVE_FRACTION, plateaus
from clamp_controller.loop_analysis import HydraulicLoop
from clamp_harness.scenarios import HYDRAULIC_PROFILE, RunOptions, ScenarioError, node_values, profile_plan
from clamp_plant.spec import MachineSpec, default_spec_path

TWIN = Path(__file__).resolve().parents[2] / 'reports' / 'validation_current' / 'split_A' / 'fitted_model.json'


def _spec_with_valve(tmp_path, scale: float) -> Path:
    """The shipped machine spec with every metering edge's nominal flow scaled (a weaker / stronger valve)."""
    tree = yaml.safe_load(default_spec_path().read_text())
    flows = tree['hydraulics']['valve']['nominal_flow_l_per_min_at_35bar_per_edge']
    for edge in flows:
        flows[edge] = flows[edge] * scale
    path = tmp_path / f'valve_{scale:g}.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


def _params(tmp_path, spec: Path) -> str:
    path = tmp_path / f'p_{spec.stem}.yaml'
    path.write_text(yaml.safe_dump({'plant': {'ros__parameters': {'machine_spec': str(spec)}}}))
    return str(path)


def test_a_weaker_valve_plans_a_lower_fast_plateau(tmp_path):
    planned = {}
    for scale in (1.0, 0.85, 0.7):
        opts = RunOptions(actuator='hydraulic', mold_mass_kg=10000.0,
                          params_file=_params(tmp_path, _spec_with_valve(tmp_path, scale)))
        planned[scale] = node_values('closing', opts)['reference']['v_fast']
        plan = profile_plan('closing', opts).plateaus[0]
        assert plan.name == 'v_fast' and plan.planned_mps == pytest.approx(planned[scale])
        assert plan.limited_by == 'valve'
    assert planned[0.7] < planned[0.85] < planned[1.0] <= HYDRAULIC_PROFILE['v_fast']


@pytest.mark.parametrize('mold', [0.0, 15000.0])
def test_the_planned_fast_plateau_never_needs_more_than_the_plans_valve_fraction(mold):
    values = node_values('closing', RunOptions(actuator='hydraulic', mold_mass_kg=mold))
    ref = values['reference']
    v_plan = ref['v_fast']
    plateau = next(p for p in plateaus(ref) if p.name == 'v_fast')
    loop = HydraulicLoop(MachineSpec.load())          # the nominal plant without effects: the plan's nominal model
    u_lim = PLAN_VALVE_FRACTION * loop.actuator.full_opening_v
    positions = np.linspace(plateau.q_low_m, plateau.q_high_m, 12)
    needed = []
    for q in positions:
        try:
            needed.append(loop.operating_point(q, -v_plan, mold, True)[4])
        except ValueError:       # its fsolve / LM does not always pass the check valve's kink (the load pulls there)
            pass
    assert len(needed) >= 8 and max(needed) <= u_lim * 1.003, (v_plan, needed)
    if v_plan < HYDRAULIC_PROFILE['v_fast']:           # lowered: the plan is at the limit, 2 % more needs more
        above = []
        for q in positions:
            try:
                above.append(loop.operating_point(q, -1.02 * v_plan, mold, True)[4])
            except ValueError:                          # no steady motion at all there: more than the valve gives
                above.append(np.inf)
        assert max(above) > u_lim
    else:
        assert mold == 0.0                              # the nominal machine without a mold keeps the stock 1.1 m/s


def test_a_heavier_mold_plans_a_lower_plateau_and_the_stock_replica_keeps_its_profile():
    fast = [node_values('closing', RunOptions(actuator='hydraulic', mold_mass_kg=m))['reference']['v_fast']
            for m in (0.0, 5000.0, 10000.0, 15000.0)]
    assert fast[0] == HYDRAULIC_PROFILE['v_fast'] and fast[1] > fast[2] > fast[3]
    stock = node_values('closing', RunOptions(actuator='hydraulic', mold_mass_kg=15000.0,
                                              overrides={'controller': {'control_law': 'sidecar_stock'}}))
    assert stock['reference']['v_fast'] == HYDRAULIC_PROFILE['v_fast']   # the recordings' own profile, not planned
    assert profile_plan('closing', RunOptions(mold_mass_kg=15000.0)) is None     # the thesis actuator: no plan


def test_a_valve_too_weak_for_any_fast_plateau_is_refused_with_one_line(tmp_path):
    opts = RunOptions(actuator='hydraulic', mold_mass_kg=15000.0,
                      params_file=_params(tmp_path, _spec_with_valve(tmp_path, 0.3)))
    with pytest.raises(ScenarioError, match='v_fast planned at .* is not above v_mp') as err:
        node_values('closing', opts)
    assert '\n' not in str(err.value)


def test_the_simulate_output_says_what_it_planned_and_the_twins_fast_plateau_is_tracked():
    from clamp_harness.loop import simulate
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    lines = []
    opts = RunOptions(actuator='hydraulic', mold_mass_kg=15000.0, fitted_model=str(TWIN), max_duration_s=5.0)
    summary = simulate('closing', opts, log=lines.append)
    fast = summary['profile_plan']['plateaus']['v_fast']
    assert fast['lowered'] and fast['requested_mps'] == HYDRAULIC_PROFILE['v_fast']
    assert fast['planned_mps'] == pytest.approx(fast['deliverable_mps']) and fast['limited_by'] == 'valve'
    assert any(line.startswith('profile plan: v_fast 1.100 m/s planned at') for line in lines)
    # the run itself: the fast plateau's reference is the planned one and the valve stays off its 10 V stop there
    from clamp_harness.loop import run_in_process
    r = run_in_process('closing', opts)
    tr = run_trace(r)
    st = next(s for s in constant_reference_stretches(tr) if s.phase == 'closing' and abs(s.v_ref_mps) > 0.8)
    assert st.v_ref_mps == pytest.approx(-fast['planned_mps'])
    sel = (tr.t_s >= st.start_s + 0.05) & (tr.t_s <= st.end_s)
    assert np.max(np.abs(tr.valve_v[sel])) < 10.0 - 1e-6
    assert st.band_rms_mps < 5e-3


def test_a_planned_profile_planned_again_is_itself_and_moved_points_keep_it():
    # a tuned file holds the planned speeds and C2C moves the deceleration points: the plan must not move them again
    opts = RunOptions(actuator='hydraulic', mold_mass_kg=15000.0, fitted_model=str(TWIN))
    ref = node_values('closing', opts)['reference']
    planned = {k: ref[k] for k in ('v_fast', 'v_mp', 'v_dk', 'v_open')}
    assert planned['v_fast'] < HYDRAULIC_PROFILE['v_fast']
    again = node_values('closing', RunOptions(actuator='hydraulic', mold_mass_kg=15000.0, fitted_model=str(TWIN),
                                              overrides={'reference': dict(planned)}))['reference']
    assert {k: again[k] for k in planned} == planned
    moved = node_values('closing', RunOptions(actuator='hydraulic', mold_mass_kg=15000.0, fitted_model=str(TWIN),
                                              overrides={'reference': {'q_dec1': 0.80, 'q_dec2': 0.47}}))['reference']
    assert moved['v_fast'] == planned['v_fast']
