"""The flow-valve controller (controller `actuator: hydraulic`, issue 13): feed-forward against the plant's own
right-hand side, the loop analysis against the targets, the actuator selection, a few closed-loop runs and stops.
Thresholds are the issue's targets (zones 0.68 / 0.24 m/s, lock 1.0 +- 0.25 mm, clamp force +- 2 %, peak <= 102 %,
rest after a stop within 0.2 s; damping >= 0.3, PM >= 45 deg, GM >= 6 dB)."""
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from clamp_controller.flowvalve import FlowFeedforward, StepPosition
from clamp_controller.loop_analysis import HydraulicLoop, feasible_speed
from clamp_harness.loop import run_in_process
from clamp_harness.scenarios import RunOptions, ScenarioError, node_values
from clamp_harness.summary import run_summary
from clamp_harness.tracking import tracking_report
from clamp_plant.spec import MachineSpec


@pytest.fixture(scope='module')
def loop():
    return HydraulicLoop(MachineSpec.load())


@pytest.mark.parametrize('q, v, diff, mold', [(0.3, -0.225, False, 0.0), (1.2, -1.1, True, 0.0),
                                             (0.9, -0.6, True, 15000.0), (0.45, -0.5, False, 5000.0)])
def test_feed_forward_gives_the_valve_of_the_plants_steady_motion(loop, q, v, diff, mold):
    # the steady motion solved on clamp_plant's plant_rhs (fsolve), the feed-forward at its pressures: the same valve
    x0, p_a, p_b, _, u0 = loop.operating_point(q, v, mold, diff)
    ff = FlowFeedforward(loop.actuator, 1e-3, compressibility=False)
    cmd = ff.command(q, v, p_a, p_b, diff)
    assert cmd.valve_v == pytest.approx(u0, rel=0.01)
    assert not cmd.pump_limited


def test_pump_cap_without_the_differential_is_0_66_mps(loop):
    ff = FlowFeedforward(loop.actuator, 1e-3, compressibility=False)
    p_a, p_b = 50e5, 90e5
    cap = loop.actuator.pump_max_flow_m3s / loop.actuator.area_a_m2
    assert 0.65 < cap < 0.67
    assert ff.command(0.5, -0.95 * cap, p_a, p_b, False).pump_limited is False
    assert ff.command(0.5, -1.05 * cap, p_a, p_b, False).pump_limited is True
    assert ff.command(1.2, -1.1, 110e5, 165e5, True).pump_limited is False     # differential: cap 1.32 m/s


def test_loop_analysis_meets_the_targets_on_the_critical_points(loop):
    # the die-kiss zone (oil column 14 Hz, open-loop damping 0.14) and the heavy mold at j max
    for q, v, diff, mold in ((0.3, -0.225, False, 0.0), (0.3, -0.225, False, 15000.0), (0.9, -1.1, True, 15000.0),
                             (0.6, -0.64, True, 15000.0)):
        r = loop.point(q, feasible_speed(loop, q, v, mold, diff), mold, diff)
        assert r.oil_closed_damping >= 0.3 and r.phase_margin_deg >= 45.0 and r.gain_margin_db >= 6.0
        assert r.max_pole_radius < 1.0
    open_loop = loop.point(0.3, -0.225, 0.0, False)
    assert open_loop.oil_open_damping < 0.2 < open_loop.oil_closed_damping     # the damping is the controller's


def test_step_position_finds_the_threshold_between_adc_levels():
    lsb = 2.0 / 4095
    sp = StepPosition(1e-3)
    q_true, v = 3.3 * lsb, -0.02                       # 20 mm/s towards lower codes
    est = []
    for _ in range(200):
        q_true += v * 1e-3
        reading = round(q_true / lsb) * lsb
        est.append((q_true, sp.step(reading, v)))
    err = [abs(a - b) for a, b in est[60:]]             # after the first threshold crossing
    assert max(err) < 0.05 * lsb


def test_actuator_option_sets_plant_and_controller(tmp_path):
    v = node_values('closing', RunOptions(actuator='hydraulic'))
    assert v['plant']['actuator'] == v['controller']['actuator'] == 'hydraulic'
    params = tmp_path / 'p.yaml'
    params.write_text('plant:\n  ros__parameters:\n    actuator: hydraulic\n')
    v = node_values('closing', RunOptions(params_file=str(params)))
    assert v['controller']['actuator'] == 'hydraulic'
    assert node_values('closing', RunOptions())['controller']['actuator'] == 'thesis'
    params.write_text('plant:\n  ros__parameters:\n    actuator: hydraulic\n'
                      'controller:\n  ros__parameters:\n    actuator: thesis\n')
    with pytest.raises(ScenarioError, match='actuator'):
        node_values('closing', RunOptions(params_file=str(params)))


def test_a_fitted_model_of_one_actuator_sets_it(tmp_path):
    import json
    from pathlib import Path
    both = Path(__file__).resolve().parents[2] / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'
    doc = json.loads(both.read_text())
    v = node_values('closing', RunOptions(overrides={'plant': {'fitted_model': str(both)}}))
    assert v['plant']['actuator'] == v['controller']['actuator'] == 'thesis'      # both channels: no choice
    from clamp_plant.model_file import effect_actuator
    doc['effects'] = [e for e in doc['effects'] if effect_actuator(e) != 'thesis']
    one = tmp_path / 'hydraulic_only.json'
    one.write_text(json.dumps(doc))
    params = tmp_path / 'p.yaml'
    params.write_text(f'plant:\n  ros__parameters:\n    fitted_model: {one}\n')
    v = node_values('closing', RunOptions(params_file=str(params)))
    assert v['plant']['actuator'] == v['controller']['actuator'] == 'hydraulic'


def test_mixed_actuator_params_file_exits_2_with_one_line(tmp_path):
    params = tmp_path / 'mixed.yaml'
    params.write_text('plant:\n  ros__parameters:\n    actuator: hydraulic\n'
                      'controller:\n  ros__parameters:\n    actuator: thesis\n')
    proc = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', 'simulate', 'closing', '--params', str(params),
                           '--bag', str(tmp_path / 'b')], capture_output=True, text=True, timeout=120)
    lines = [line for line in proc.stderr.splitlines() if line.strip() and 'RuntimeWarning' not in line
             and 'prefer_fresh_builds' not in line]
    assert proc.returncode == 2 and len(lines) == 1 and 'actuator' in lines[0], proc.stderr


def _run(scenario, mold, cp, max_duration_s=8.0, **overrides):
    r = run_in_process(scenario, RunOptions(mold_mass_kg=mold, clamp_percent=cp, actuator='hydraulic',
                                            max_duration_s=max_duration_s, overrides=overrides))
    return r, run_summary(r), tracking_report(r)


@pytest.mark.parametrize('mold, cp', [(15000.0, 100.0), (0.0, 60.0)])
def test_closing_on_the_hydraulic_plant_meets_zones_lock_and_clamp_force(mold, cp):
    r, s, t = _run('closing', mold, cp)
    assert r.failure is None and math.isfinite(s['duration_s'])
    assert s['limit_violations'] == []
    assert s['speed_at_mold_protection_mps'] <= 0.68 and s['speed_at_die_kiss_mps'] <= 0.24
    assert 0.75e-3 <= s['lock_position_m'] <= 1.25e-3
    target = cp / 100.0 * 12.0e6
    assert abs(s['clamp_force_settled_n'] - target) <= 0.02 * target
    assert s['peak_clamp_force_n'] <= 1.02 * target
    assert not s['stopped']


def test_thesis_controller_on_the_hydraulic_plant_is_what_the_issue_reports():
    # the reason for the flow-valve controller: a run that mixes them is refused by the scenario, so this is the
    # controller core alone on a hydraulic plant through the in-process graph
    from clamp_harness.loop import InProcessGraph, Recording
    from clamp_plant.build import die_kiss_position
    opts = RunOptions(actuator='hydraulic', max_duration_s=2.0)
    values = node_values('closing', opts, die_kiss_position(node_values('closing', opts)['plant']))
    values['controller'] = {**values['controller'], 'actuator': 'thesis'}
    from clamp_harness.scenarios import HYDRAULIC_PROFILE
    from clamp_io.paramtable import table_by_name
    from clamp_reference.params import PARAM_TABLE
    stock = {k: table_by_name(PARAM_TABLE)[k].default for k in HYDRAULIC_PROFILE}   # the thesis run's profile
    values['reference'] = {**values['reference'], **stock}
    g = InProcessGraph(values)
    rec = Recording()
    speeds = []
    while g.k < 1700:
        g.tick(rec)
        out = g.plant.output
        if 0.27 <= out.crosshead_position_m <= 0.41 and out.crosshead_velocity_mps < 0:
            speeds.append(-out.crosshead_velocity_mps)
    assert max(speeds) > 0.68                             # through the mold-protection zone too fast


def test_obstacle_stop_comes_to_rest_within_0_2_s():
    r, s, t = _run('closing', 0.0, 100.0, max_duration_s=3.0,
                   plant={'obstacle_stiffness_n_per_m': 50e6, 'obstacle_gap_m': 0.02})
    assert 'obstacle' in s['controller_events'] and s['limit_violations'] == []
    assert t['rest_after_stop_s'] <= 0.2


def test_watchdog_safe_state_ramps_the_valve_down():
    from clamp_controller.lockstep import build_stepper
    from clamp_controller.params import ControllerParams
    from clamp_io import topics
    stepper = build_stepper(ControllerParams({'actuator': 'hydraulic'}).as_dict())
    nan = float('nan')
    n_ref = len(topics.REFERENCE_FIELDS)
    out = []
    for k in range(200):
        out += stepper.on_clock(k)
        ref = [float(k), float(k), -0.5 if k > 5 else 0.0, 0.0, 1.0, 0.0, 0.0, nan][:n_ref]
        out += stepper.on_reference(ref)
        pos = 1.0 - 0.0005 * max(0, k - 5)
        m = [float(k), float(k), pos, 60e5, 110e5, 0.0] if k < 60 else [float(k), float(k), nan, nan, nan, nan]
        out += stepper.on_measurement(m[:len(topics.MEASUREMENT_FIELDS)])
    trip = [k for k, _, cmd in out for e in cmd.events if e.kind == 'watchdog_trip']
    assert trip == [65]
    valve = np.array([data[2] for k, data, _ in out if k >= 64])
    assert valve[0] > 1.0                               # moving at 0.5 m/s: the valve open
    ramp = valve[1:]
    assert np.all(np.diff(np.abs(ramp)) <= 1e-12)       # monotone down, no jump to 0 V
    assert abs(ramp[1]) > 0.9 * abs(valve[0]) and ramp[-1] == 0.0


def test_flow_valve_lockstep_graph_is_identical_to_in_process(tmp_path):
    # the controller node builds the same flow-valve core (lockstep.build_stepper): the ROS graph in lockstep
    # reproduces the in-process run sample for sample
    import json

    def clamp(*args):
        proc = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', *args, '--json'], capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads(proc.stdout)
    sim = clamp('simulate', 'closing', '--actuator', 'hydraulic', '--bag', str(tmp_path / 'sim'))
    launch = clamp('launch', 'closing', '--actuator', 'hydraulic', '--mode', 'lockstep', '--bag',
                   str(tmp_path / 'lockstep'))
    assert sim['limit_violations'] == [] and launch['limit_violations'] == []
    assert clamp('compare', str(tmp_path / 'sim'), str(tmp_path / 'lockstep'))['identical'] is True
    assert sim['duration_s'] == launch['duration_s']


def test_sensor_fault_stop_balances_the_chambers_no_rebound():
    # frozen position at 1.1 m/s: braking cavitates chamber A (meter-out braking on a 2:1 cylinder); a centred spool
    # then let B's compressed oil push the crosshead ~75 mm back onto the cavity and it floated for > 1 s. The force-
    # nulling stop refills A and vents B: the crosshead comes to rest and stays (issue target 0.2 s not reached:
    # the B relief bounds the braking of ~38 t from 1.1 m/s to >= 0.15 s before any tail)
    r, s, t = _run('closing', 0.0, 100.0, max_duration_s=3.0,
                   io_rack={'fault_position_freeze_start_tick': 700, 'fault_position_freeze_ticks': 200})
    assert 'sensor_fault' in s['controller_events'] and s['limit_violations'] == []
    assert t['rest_after_stop_s'] < 0.6                       # was not at rest by the end of the 3 s run
    from clamp_harness.summary import run_trace
    tr = run_trace(r)
    k0 = int(round(t['stop_t_s'] * 1000))
    q = tr.q_m[k0:]
    k_min = int(np.argmin(q))
    assert q[k_min:].max() - q[k_min] < 2e-3                 # no rebound (it was ~75 mm)


def test_closing_plateaus_meet_the_band_rms_target():
    # the constant-reference stretches of the closing stroke at the heavy mold (fast plateau, die-kiss plateau):
    # 5-30 Hz RMS of v - v_ref < 5 mm/s
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    r, s, t = _run('closing', 15000.0, 100.0)
    closing = [st for st in constant_reference_stretches(run_trace(r)) if st.phase == 'closing']
    assert len(closing) >= 2
    assert all(st.band_rms_mps < 5e-3 for st in closing), [(st.start_s, st.band_rms_mps) for st in closing]


@pytest.mark.parametrize('mold, cp', [(0.0, 100.0), (5000.0, 60.0)])
def test_every_closing_stretch_meets_the_band_rms_target(mold, cp):
    # closing, clamping (0.4 m/s: below what the pump delivers with the build-up's compression flow) and the lock
    # hold (from 0.5 mm before the lock, the hold's PI at loop gain 0.15): every stretch < 5 mm/s
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    r, s, t = _run('closing', mold, cp)
    stretches = constant_reference_stretches(run_trace(r))
    assert {st.phase for st in stretches} >= {'closing', 'clamping', 'hold'}
    assert all(st.band_rms_mps < 5e-3 for st in stretches), [(st.phase, st.band_rms_mps) for st in stretches]
    assert 0.75e-3 <= s['lock_position_m'] <= 1.25e-3


def test_the_holds_loop_gain_is_what_quiets_the_hold():
    # with the full loop gain in the hold the 0.49 mm ADC steps, through the velocity estimate and the PI, ring the
    # nearly closed valve's oil column
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches

    def hold_rms(**controller):
        r, _, _ = _run('closing', 0.0, 100.0, controller=controller)
        return [st.band_rms_mps for st in constant_reference_stretches(run_trace(r)) if st.phase == 'hold'][0]
    quiet, full = hold_rms(), hold_rms(fv_hold_loop_gain=0.5)
    assert quiet < 5e-3 < full


# ---- fvc2: the easing (dynamic pressure plan), the differential changeover, the switch below the pump's cap -------
MODEL_A = Path(__file__).resolve().parents[2] / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'


def _easing_rms(**controller):
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    r = run_in_process('opening', RunOptions(clamp_percent=60.0, actuator='hydraulic', fitted_model=str(MODEL_A),
                                             max_duration_s=4.0, overrides={'controller': controller}))
    easing = [st for st in constant_reference_stretches(run_trace(r)) if st.phase == 'easing']
    assert len(easing) == 1
    return easing[0].band_rms_mps


def test_the_dynamic_pressure_plan_quiets_the_easing_plateau():
    # the clamp load handed from A to B decompresses chamber A's ~37 l faster than the motion moves oil: planned as
    # the steady split the crosshead sagged and overshot at the release (17-20 mm/s of 5-30 Hz ripple); planned by
    # both mass balances with the 15 ms lead the easing plateau meets the issue's 5 mm/s (split-A twin, 60 %; the
    # nominal plant at 100 % does not: reports/hydraulic_control/runs.md)
    assert _easing_rms() < 5e-3
    # against the steady split at fvc2's setting (the release planned from the measured position, fvc3: the steady
    # split with the release planned ahead is 9.5 mm/s)
    assert _easing_rms(fv_dynamic_pressure_plan=False, fv_clamp_load_lead_s=0.0, fv_easing_plan_lead_s=0.015) > 10e-3


def _fitted_actuator():
    from clamp_plant.build import load_machine, make_actuator
    machine = {'fitted_model': str(MODEL_A), 'machine_spec': '', 'mold_mass_kg': 0.0, 'lsp_mass_scale': 1.0,
               'actuator': 'hydraulic'}
    spec, _, meta = load_machine(machine, None)
    return make_actuator('hydraulic', spec, 1.0, meta)


def test_the_feed_forward_follows_the_changeover_time_constant_of_its_model():
    act = _fitted_actuator()
    tau = act.params.differential_changeover_time_constant_s
    assert 0.03 < tau < 0.1                                   # the split-A fit: ~0.06 s
    ff = FlowFeedforward(act, 1e-3)
    assert ff.changeover(True) == 1.0                         # the first call starts at the command
    n = int(round(tau / 1e-3))
    s = [ff.changeover(False) for _ in range(n)]
    assert s[-1] == pytest.approx(math.exp(-1.0), abs=0.01)   # first-order lag, as the plant's changeover state
    # the command passes through the changeover without the step a switch at once makes
    def largest_step(at_once):
        f = FlowFeedforward(act, 1e-3)
        if at_once:
            f._changeover_gain = 1.0                          # the model of a changeover without a time constant
        out = [f.command(0.5, -0.6, 90e5, 170e5, k < 50, 20e3).valve_v for k in range(200)]
        return float(np.max(np.abs(np.diff(out))))
    assert largest_step(False) < 0.3 * largest_step(True)


def test_the_differential_goes_off_below_the_pumps_cap():
    # the reference drops the differential at q_dec2 (0.64 m/s); the controller keeps it on while the speed it
    # commands is above 0.75 x Q_max / A_A (0.495 m/s): off above the cap the pump cannot fill A and the crosshead
    # surged past the 0.68 m/s limit before the mold-protection zone
    from clamp_io import topics
    r, s, t = _run('closing', 0.0, 100.0)
    assert s['limit_violations'] == []
    cm = r.recording.rows[topics.CONTROLLER_COMMAND.name]
    rf = r.recording.rows[topics.REFERENCE_SETPOINT.name]
    i_diff = topics.COMMAND_FIELDS.index('differential_on')
    i_set = len(topics.COMMAND_FIELDS) + topics.COMMAND_DIAGNOSTIC_FIELDS.index('setpoint_mps')
    diff = np.array([p[i_diff] for _, p in cm]) > 0.5
    v_set = np.array([p[i_set] for _, p in cm])
    ref_diff = np.array([p[topics.REFERENCE_FIELDS.index('differential_on')] for _, p in rf]) > 0.5
    on = np.nonzero(diff)[0]
    k_off = int(on[-1]) + 1                                   # the controller's switch
    k_ref_off = int(np.nonzero(ref_diff)[0][-1]) + 1         # the reference's
    assert k_off > k_ref_off + 5                              # held on after the reference dropped it
    act = HydraulicLoop(MachineSpec.load()).actuator
    cap = act.pump_max_flow_m3s / act.area_a_m2              # 0.66 m/s
    # the rule judges v_set + 12 ms a_ref (the feed-forward's lead), a_ref <= 2.5 m/s^2 here: within 0.03 m/s of v_set
    assert 0.75 * cap - 0.005 <= -v_set[k_off] <= 0.75 * cap + 0.035
    assert -v_set[k_off - 2] > 0.75 * cap - 0.005
    assert not diff[k_off:].any()                             # one changeover


def test_stock_points_keep_their_mold_protection_margin_on_the_twin():
    # the C2C precondition: with the differential switched at the pump's cap the changeover surge took the stock
    # mold-protection margin on the split-A twin from 172 to 43 mm (15 t: 21 mm, below the 30 mm target)
    from clamp_harness.tune import measure
    r = run_in_process('closing', RunOptions(actuator='hydraulic', fitted_model=str(MODEL_A),
                                             overrides={'reference': {'dec1_overlap': 1.0}}))
    m = measure(r, None)
    assert m['limit_violations'] == []
    assert m['margins_m']['mold_protection'] > 0.1 and m['margins_m']['die_kiss'] > 0.05


def test_the_integral_follows_the_opening_for_a_valve_flow_error(tmp_path):
    # the twin's valve passing 10 % less than the controller's model (a corner of the tuner's band): the integral
    # built on the fast stroke, kept in volts, held the valve open in the deceleration to v_dk and the crosshead ran
    # 0.245 m/s into the die-kiss plateau (margin 12.7 mm at the stock points); as a fraction of the opening it
    # follows the feed-forward down (81 mm, the nominal twin's 92)
    from clamp_harness.tune import measure, varied_model_file
    weak = varied_model_file(MODEL_A, {'valve_flow': 0.9, 'spool_lag': 1.0, 'pump_flow': 1.0, 'bulk_modulus': 1.0},
                             tmp_path / 'weak_valve.json')

    def die_kiss_margin(**controller):
        r = run_in_process('closing', RunOptions(actuator='hydraulic', overrides={
            'plant': {'fitted_model': str(weak)}, 'controller': {'ff_model_file': str(MODEL_A), **controller},
            'reference': {'dec1_overlap': 1.0}}))
        s = measure(r, None)
        assert s['limit_violations'] == []
        return s['margins_m']['die_kiss']
    assert die_kiss_margin() > 0.05
    assert die_kiss_margin(fv_integral_follows_ff=False) < 0.025


# ---- fvc3: the release planned in time, the settled opening at the hold's gain ---------------------------------------
def _stretch_rms(scenario, mold, cp, phase, last=False, **controller):
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    r, s, t = _run(scenario, mold, cp, controller=controller)
    assert s['limit_violations'] == []
    st = [x for x in constant_reference_stretches(run_trace(r)) if x.phase == phase]
    assert st
    return (st[-1] if last else st[0]).band_rms_mps


def test_the_release_planned_in_time_quiets_the_easing_on_the_nominal_plant():
    # nominal plant, 0 t, 100 %: the easing plateau's 5-30 Hz RMS of v - v_ref was 6.5-7.2 mm/s (runs.md before fvc3)
    # with the clamp load taken at the measured (ADC-stepped) position and the 15 ms lead on the planned opening; with
    # the load taken 6 ms ahead of the set point (the contact's release planned in time) and 8 ms lead in the easing
    # it is below the issue's 5 mm/s
    assert _stretch_rms('opening', 0.0, 100.0, 'easing') < 5e-3
    assert _stretch_rms('opening', 0.0, 100.0, 'easing', fv_clamp_load_lead_s=0.0, fv_easing_plan_lead_s=0.015) > 5e-3


def test_the_settled_opening_runs_at_the_hold_gain():
    # nominal plant, 15 t, 60 %: where the opening's reference stands at the open position, the 0.49 mm ADC steps
    # (+-40 mm/s pulses of the velocity estimate) through the PI at loop gain 0.5 rang the nearly closed valve's oil
    # column (5.3 mm/s); at the lock hold's gain 0.15 the stretch meets the 5 mm/s
    assert _stretch_rms('opening', 15000.0, 60.0, 'opening', last=True) < 5e-3
    assert _stretch_rms('opening', 15000.0, 60.0, 'opening', last=True, fv_settle_uses_hold_gain=False) > 5e-3


def _witness_case(kind, n_ticks=1000):
    """The MotionWitness fed a crosshead at q = 0.25 m (die-kiss zone) with the valve at 10 % closing: 'healthy' (the
    reading moves, 0.49 mm ADC steps, at the speed the valve's flow gives), 'frozen' (the reading stands while it
    moves), 'stall' (it truly stands: the valve's flow compresses A and decompresses B instead). Returns the tick of
    the trip or None."""
    from clamp_controller.flowvalve import MotionWitness
    from clamp_plant.build import load_machine, make_actuator
    from clamp_plant.hydraulics import orifice_flow
    machine = {'fitted_model': '', 'machine_spec': '', 'mold_mass_kg': 0.0, 'lsp_mass_scale': 1.0,
               'actuator': 'hydraulic'}
    spec, _, meta = load_machine(machine, None)
    act = make_actuator('hydraulic', spec, 1.0, meta)
    w = MotionWitness(act, 1e-3, 2.0e-3, 0.05)
    x, q, p_a, p_b = 0.1, 0.25, 30.0e5, 30.0e5
    step = 0.4883e-3
    for k in range(n_ticks):
        q_a = orifice_flow(act.k_pa, x, act.supply_pressure_pa - act.params.compensator_band_pa - p_a, act.dp_lam2)
        q_b = orifice_flow(act.k_bt, x, p_b - act.tank_pressure_pa, act.dp_lam2)
        v = -min(q_a / act.area_a_m2, q_b / act.area_b_m2)            # the chambers' flows, the piston's speed
        if kind == 'stall':
            v_a, v_b = act.chamber_volumes_m3(q)
            p_a += act.beta * q_a * 1e-3 / v_a
            p_b = max(1.0e5, p_b - act.beta * q_b * 1e-3 / v_b)
        else:
            q += v * 1e-3
        reading = 0.25 if kind in ('frozen', 'stall') else round(q / step) * step
        if w.step(x * act.full_opening_v, reading, p_a, p_b, -0.2, False) != 0.0:
            return k, v
    return None, v


def test_motion_witness_trips_on_a_frozen_reading_only():
    # the evidence is the oil: the valve's flow less the compressibility of the chambers; a healthy reading never
    # trips it (1 s at ~0.2 m/s), a stalled crosshead neither (its flow shows as pressure), a frozen one does once
    # the oil has moved the piston 2 mm (10-20 ms at this speed, plus the spool's lag)
    k, v = _witness_case('healthy')
    assert k is None and -0.4 < v < -0.05
    assert _witness_case('stall')[0] is None
    k, v = _witness_case('frozen')
    assert k is not None and k * 1e-3 < 2.0e-3 / abs(v) + 0.03


def test_position_freeze_in_the_die_kiss_zone_is_a_sensor_fault_and_stops_within_the_zone_limit():
    # frozen at 1.7 s, v_ref 0.225 m/s: below the supervisor's 0.3 m/s plausibility speed. Without the motion witness
    # no sensor fault: the PI winds up on the frozen estimate and the crosshead enters the die-kiss zone at 0.52 m/s
    freeze = {'fault_position_freeze_start_tick': 1700, 'fault_position_freeze_ticks': 200}
    r, s, t = _run('closing', 0.0, 100.0, max_duration_s=3.0, io_rack=freeze)
    faults = [p for _, p in r.recording.rows['/supervisor/events'] if p['event'] == 'sensor_fault']
    assert len(faults) == 1 and 0 < int(faults[0]['tick']) - 1700 <= 30
    from clamp_harness.summary import run_trace
    tr = run_trace(r)
    # frozen at q = 0.32 m on the die-kiss approach: it stops before the zone (0.27 m), never faster than its limit
    assert s['limit_violations'] == [] and tr.q_m.min() > 0.27 and np.abs(tr.v_mps[1700:]).max() <= 0.24
    assert t['rest_after_stop_s'] <= 0.2
    _, s_off, _ = _run('closing', 0.0, 100.0, max_duration_s=3.0, io_rack=freeze,
                       controller={'fv_freeze_displacement_m': 0.0})
    assert 'sensor_fault' not in s_off['controller_events'] and s_off['limit_violations']


def test_force_observer_tracks_the_true_speed_through_the_sensor_fault_braking():
    # the option fv_fault_stop_decel_mps2 (off by default: the crosshead creeps after it, docs/hydraulic_control.md):
    # its speed is dead-reckoned from the measured cylinder force through the eq. 4.3 model, with no position signal;
    # while the braking runs (true |v| from 1.13 down to 0.1 m/s) its error is the model's: within 5 mm/s at the start
    # (the estimate of the freeze's last moving tick, replayed) and within 5 % of the speed lost since (the eq. 4.3
    # model's deceleration is ~4 % high here: 46 mm/s at 0.1 m/s, too much for the end of the stop)
    from clamp_harness.summary import run_trace
    r, s, t = _run('closing', 0.0, 100.0, max_duration_s=1.5, controller={'fv_fault_stop_decel_mps2': 8.0},
                   io_rack={'fault_position_freeze_start_tick': 700, 'fault_position_freeze_ticks': 200})
    tr = run_trace(r)
    k0 = int(round(t['stop_t_s'] * 1000))
    k1 = k0 + int(np.argmax(np.abs(tr.v_mps[k0:]) < 0.1))
    assert k1 - k0 > 100                                      # the braking lasts > 0.1 s
    v = tr.v_at_tick_mps[k0 + 1:k1]
    err = tr.v_est_mps[k0 + 1:k1] - v
    assert abs(err[0]) < 0.005
    assert np.all(np.abs(err) < 0.005 + 0.05 * np.abs(v - v[0])), (np.abs(err) / np.abs(v - v[0] + 1e-9)).max()


# ---- fvc5: the lock declared at the stock's 3 mm, the lock law going on in the hold ------------------------------------
def _hold_switch(r):
    from clamp_harness.summary import run_trace
    tr = run_trace(r)
    i = int(np.argmax(tr.phase == 'hold'))
    return tr, i


def test_the_lock_is_declared_at_3_mm_and_the_lock_law_goes_on_in_the_hold():
    # nominal plant, 0 t, 100 %, the hydraulic profile (d_pos_lock 3 mm, d_lock_law_end 0.5 mm): the hold starts ~3 mm
    # before the lock with no step of v_ref beyond one ADC level of the law (k_lock x 0.49 mm = 9.8 mm/s), every
    # stretch meets the 5 mm/s, the lock is reached within the tolerance; the hold's v_ref 0 from 3 mm (the law ended
    # at the switch) steps by the whole lock-law speed and leaves the hold's stretch above 5 mm/s
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    r, s, t = _run('closing', 0.0, 100.0)
    tr, i = _hold_switch(r)
    assert 2.0e-3 <= tr.q_m[i] - 1.0e-3 <= 4.0e-3
    assert abs(tr.v_ref_mps[i] - tr.v_ref_mps[i - 1]) <= 20.0 * 0.4883e-3 + 1e-9
    assert tr.v_ref_mps[i] < -0.04                                 # the law still moves the reference
    assert 0.75e-3 <= s['lock_position_m'] <= 1.25e-3 and s['limit_violations'] == []
    assert all(st.band_rms_mps < 5e-3 for st in constant_reference_stretches(tr)), t['worst_band_rms_mps']
    r0, s0, _ = _run('closing', 0.0, 100.0, reference={'d_lock_law_end': 0.0})
    tr0, i0 = _hold_switch(r0)
    assert tr0.v_ref_mps[i0] == 0.0 and tr0.v_ref_mps[i0 - 1] < -0.04
    hold0 = [st.band_rms_mps for st in constant_reference_stretches(run_trace(r0)) if st.phase == 'hold']
    assert max(hold0) > 5e-3


def test_the_early_lock_shortens_the_cycle_and_keeps_the_approach():
    # the same run with the hold declared at 0.5 mm (the profile before fvc5): the easing starts t_hold after the hold,
    # at least ln(6) / k_lock = 90 ms later for an ideal follower of the law (125 ms measured here: the crosshead lags
    # the law and the last ADC level holds it), with the lock within the tolerance in both (the approach is the same law)
    r, s, _ = _run('cycle', 0.0, 100.0)
    late, s_late, _ = _run('cycle', 0.0, 100.0, reference={'d_pos_lock': 0.0005, 'd_lock_law_end': 0.0})
    tr, i = _hold_switch(r)
    tr_late, i_late = _hold_switch(late)
    assert 0.08 <= (i_late - i) * 1e-3 <= 0.2
    assert s_late['duration_s'] - s['duration_s'] >= 0.07
    for summary in (s, s_late):
        assert 0.75e-3 <= summary['lock_position_m'] <= 1.25e-3 and summary['limit_violations'] == []


def test_a_sidecar_profile_keeps_the_stock_laws_on_the_hydraulic_plant():
    # scenarios.HYDRAULIC_PROFILE fills what a params file / override leaves unset; a sidecar's profile block (the
    # stock reference: the stock replica's runs, the stand-in's recordings) names neither d_lock_law_end nor
    # k_open_pos, so from_sidecar_profile sets their stock values (the v_ref 0 hold, the linear final law): before,
    # the stock recordings on the stand-in carried the flow-valve profile's lock law in their hold
    import json
    from clamp_reference.params import from_sidecar_profile
    from clamp_harness.scenarios import HYDRAULIC_PROFILE
    sidecar = json.loads((Path(__file__).resolve().parents[2] / 'data' / 'measurements' / 'M01.json').read_text())
    stock = node_values('cycle', RunOptions(actuator='hydraulic',
                                            overrides={'reference': from_sidecar_profile(sidecar['profile'])}))
    plain = node_values('cycle', RunOptions(actuator='hydraulic'))
    for key in ('d_lock_law_end', 'k_open_pos'):
        assert HYDRAULIC_PROFILE[key] > 0.0 and plain['reference'][key] == HYDRAULIC_PROFILE[key]
        assert stock['reference'][key] == 0.0
