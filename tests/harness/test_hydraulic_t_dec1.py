"""The hydraulic tuning profile's first deceleration time per mold mass (tune.HYDRAULIC_T_DEC1_S,
hydraulic_deceleration_time_s): where a tuning takes it from, that the stock runs keep theirs, and that the table is
the braking-force rule of benchmarks/t_dec1_braking.py on the twin the C2C benchmark tunes on."""
import json
from pathlib import Path

import pytest

from clamp_harness.scenarios import HYDRAULIC_PROFILE, RunOptions, node_values
from clamp_harness.tune import HYDRAULIC_T_DEC1_S, hydraulic_deceleration_time_s as hydraulic_t_dec1_s, tuning_profile
from project_data import load_benchmark

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / 'reports' / 'validation_current' / 'split_A' / 'fitted_model.json'
SIDECAR_T_DEC1_S = json.loads((ROOT / 'data' / 'measurements' / 'M01.json').read_text())['profile']['t_dec1']


def test_the_table_is_monotone_in_the_mold_mass_and_not_shorter_than_the_machines_own_setting():
    masses = [m for m, _ in HYDRAULIC_T_DEC1_S]
    times = [t for _, t in HYDRAULIC_T_DEC1_S]
    assert masses == sorted(masses) and masses[0] == 0.0 and masses[-1] == 15000.0
    assert times == sorted(times)                          # a heavier mold never brakes in a shorter ramp
    assert min(times) >= SIDECAR_T_DEC1_S == 0.25


def test_between_the_table_masses_the_time_is_interpolated_and_rounded_up_to_10_ms():
    (m0, t0), (m1, t1) = HYDRAULIC_T_DEC1_S[-2], HYDRAULIC_T_DEC1_S[-1]
    assert t1 > t0
    mid = hydraulic_t_dec1_s(0.5 * (m0 + m1))
    assert 0.5 * (t0 + t1) <= mid < 0.5 * (t0 + t1) + 0.01 and round(mid * 100) == pytest.approx(mid * 100)
    for m, t in HYDRAULIC_T_DEC1_S:
        assert hydraulic_t_dec1_s(m) == t
    assert hydraulic_t_dec1_s(20000.0) == HYDRAULIC_T_DEC1_S[-1][1]


class _Seen(Exception):
    """Raised by the stand-in tuner: the options `clamp tune` would tune with, no cycle run."""


def test_a_hydraulic_tuning_takes_it_for_its_mold_mass_the_stock_runs_keep_theirs_and_a_file_value_wins(
        tmp_path, monkeypatch):
    for mold in (0.0, 10000.0, 15000.0):
        assert tuning_profile(mold, 'hydraulic') == {'dec1_overlap': 1.0, 't_dec1': hydraulic_t_dec1_s(mold)}
        stock = node_values('closing', RunOptions(actuator='hydraulic', mold_mass_kg=mold))['reference']
        assert stock['t_dec1'] == HYDRAULIC_PROFILE['t_dec1']     # `clamp simulate` without a params file
    # what `clamp tune` runs: the tuning profile, unless the params file sets the value (cli.cmd_tune)
    import clamp_harness.tune as tune_mod
    from clamp_harness import cli

    def seen(scenario, opts, cycles, log=None, definition=None):
        raise _Seen(opts.overrides.get('reference', {}))
    monkeypatch.setattr(tune_mod, 'tune', seen)
    params = tmp_path / 'p.yaml'
    params.write_text('reference:\n  ros__parameters:\n    t_dec1: 0.33\n')
    got = []
    for extra in ([], ['--params', str(params)]):
        with pytest.raises(_Seen) as exc:
            cli.cmd_tune(cli.build_parser().parse_args(['tune', 'closing', '--actuator', 'hydraulic',
                                                        '--mold-mass', '10000', '--cycles', '1', *extra]))
        got.append(exc.value.args[0])
    assert got[0]['t_dec1'] == hydraulic_t_dec1_s(10000.0) == HYDRAULIC_T_DEC1_S[2][1]
    assert 't_dec1' not in got[1]                               # the file's 0.33 s stays


def test_the_table_is_the_braking_force_rule_on_the_current_twin():
    """Each table value: the planned peak braking force of the ramp from q_dec1 0.75 m (fitted model, mass +5 %) is
    within 0.9 x (p_relief - p_supply) A_B, and 10 ms shorter it is not (unless the value is the sidecar floor)."""
    bench = load_benchmark('t_dec1_braking')
    from clamp_io.paramtable import table_by_name
    from clamp_plant.build import load_machine, make_actuator
    from clamp_plant.model_file import fitted_feedforward_model
    from clamp_reference.params import PARAM_TABLE
    spec, _, meta = load_machine({'fitted_model': str(MODEL), 'machine_spec': '', 'mold_mass_kg': 0.0,
                                  'lsp_mass_scale': 1.0, 'actuator': 'hydraulic'}, None)
    act = make_actuator('hydraulic', spec, 1.0, meta)
    cap = 0.9 * (act.params.relief_pressure_pa - act.supply_pressure_pa) * act.area_b_m2
    assert 120e3 < cap / 0.9 < 130e3                      # the ~125 kN docs/hydraulic_control.md names
    v_fast, v_mp = HYDRAULIC_PROFILE['v_fast'], table_by_name(PARAM_TABLE)['v_mp'].default
    for mold, t in HYDRAULIC_T_DEC1_S:
        centre = min(mold, spec.bodies.mold_max_on_lsp_kg / 1.05)
        ff = fitted_feedforward_model(str(MODEL), centre, 'hydraulic')
        assert bench.peak_braking_force_n(ff, 0.75, t, v_fast, v_mp) <= cap, mold
        if t > SIDECAR_T_DEC1_S + 1e-9:
            assert bench.peak_braking_force_n(ff, 0.75, round(t - 0.01, 2), v_fast, v_mp) > cap, mold
