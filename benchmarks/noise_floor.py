"""The noise floor of `clamp validate`'s held-out residuals on M01-M05 (issue 14, must-show 3): synthetic recordings
with the sidecars' quantisation and noise and no model error; their residual after the fit is the floor.

Per split S (reports/validation_current/split_S): every recording of the split (fit and held out) is made again by
the split's fitted plant (its fitted_model.json on the hydraulic actuator: the model `clamp validate` ended with),
driven open loop by the recording's valve command as the valve saw it, from the measured start, with the
recording's mold mass and clamp setting (benchmarks/must_show4.py's replay). The plant's y(t_k) becomes row k, then
the sensors of the sidecar: the position sensor's resolution (sensors.position.sensor_resolution_m, 40 um), a white
Gaussian noise, the 12-bit ADC (sensors.position.adc_step_m over range_m); each chamber pressure a white Gaussian
noise and its 12-bit ADC (sensors.pressure_*.adc_step_bar over range_bar). The sidecars declare no noise level; it
is estimated from the measured recording itself: over its `hold` phase (the crosshead locked, the pressures held)
the sample-to-sample differences, std(diff) / sqrt(2), less the ADC's quantisation variance step^2 / 12 (an upper
bound on the white noise: the pressures' own fast variation during the hold counts as noise too). The valve
command, the differential command, the reference and the phase are the recording's.

The floor is the residual of these recordings after the fit: the split's accepted effects, both channels, refitted
jointly on the synthetic fit recordings (the mechanics: candidates.fit from the split's values; the hydraulic
actuator: hydraulic_channel.joint_fit on the chamber pressures from the split's values), then the held-out
synthetic recordings' RMS residual, as `clamp validate` reports it (mechanics: the equation-error force residual
over the fit mask; actuator: the hydraulic replay's force residual). Not redone: the selection (which effects);
the floor is that of the model the split selected. Also given: the residual of the generating values themselves
(no refit), which differs from the floor by what the fit takes out of the noise and by any difference between
the analysis's inverse model and the plant's forward model (that difference is no noise but no model error of the
machine either: the floor includes it).

    .venv/bin/python benchmarks/noise_floor.py [--reports reports/validation_current] [--seed 0]
Prints a JSON object; benchmarks/must_show3.py calls `floors()` and reports it beside the cuts.
"""
import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import must_show4                                             # noqa: E402   the replay of the recorded valve

from clamp_analysis import candidates as cand_mod              # noqa: E402
from clamp_analysis import hydraulic_channel                   # noqa: E402
from clamp_analysis.measurement import load_measurement        # noqa: E402
from clamp_analysis.residuals import by_phase, prepare, rms    # noqa: E402
from clamp_analysis.validate import ValidationSettings         # noqa: E402
from clamp_plant.spec import MachineSpec                       # noqa: E402

BAR = 1e5


def quantise(x, step, lo, hi):
    return np.clip(lo + np.round((np.asarray(x, float) - lo) / step) * step, lo, hi)


def hold_noise(x, phase, step):
    """White noise std of a quantised signal from its `hold` phase: std(diff) / sqrt(2), less step^2 / 12."""
    y = np.asarray(x, float)[np.asarray(phase) == 'hold']
    if y.size < 50:
        return 0.0
    s2 = np.var(np.diff(y)) / 2.0 - step ** 2 / 12.0
    return float(np.sqrt(max(s2, 0.0)))


def sensors(meas) -> dict:
    sc = meas.sidecar['sensors']
    pos, pa, pb = sc['position'], sc['pressure_A'], sc['pressure_B']
    out = {'position': {'range_m': pos['range_m'], 'adc_step_m': pos['adc_step_m'],
                        'sensor_resolution_m': pos.get('sensor_resolution_m'),
                        'noise_m': hold_noise(meas.crosshead_position_m, meas.phase, pos['adc_step_m'])}}
    for key, s, x in (('p_a', pa, meas.p_a_pa), ('p_b', pb, meas.p_b_pa)):
        out[key] = {'range_bar': s['range_bar'], 'adc_step_bar': s['adc_step_bar'],
                    'noise_bar': hold_noise(x / BAR, meas.phase, s['adc_step_bar'])}
    return out


def synthetic(meas, model: Path, rng, ideal: bool = False) -> tuple:
    """(Measurement made by the fitted plant with the sidecar's sensors, the sensor figures used). `ideal`: the
    plant's outputs as they are (no noise, no quantisation): what is left then is no sensor's."""
    r = must_show4.replay(meas, must_show4.plant_values(meas, 'fitted', model))
    if r['stopped']:
        raise RuntimeError(f'{meas.recording_id}: the fitted plant stopped ({r["stopped"]})')
    s = sensors(meas)
    n = r['ticks']
    p = s['position']
    if ideal:
        q, pa, pb = r['q'], r['pa'], r['pb']
    else:
        q = r['q'] + rng.normal(0.0, p['noise_m'], n)
        if p['sensor_resolution_m']:
            q = np.round(q / p['sensor_resolution_m']) * p['sensor_resolution_m']
        q = quantise(q, p['adc_step_m'], *p['range_m'])
        press = []
        for key, x in (('p_a', r['pa']), ('p_b', r['pb'])):
            c = s[key]
            y = x / BAR + rng.normal(0.0, c['noise_bar'], n)
            press.append(quantise(y, c['adc_step_bar'], *c['range_bar']) * BAR)
        pa, pb = press
    cut = lambda a: np.asarray(a)[:n]
    m = replace(meas, recording_id=f'{meas.recording_id}_synthetic', path=f'<synthetic {meas.recording_id}>',
                t_s=cut(meas.t_s), crosshead_position_m=q, valve_command_v=cut(meas.valve_command_v),
                reference_velocity_mps=cut(meas.reference_velocity_mps), differential_on=cut(meas.differential_on),
                phase=cut(meas.phase), p_a_pa=pa, p_b_pa=pb,
                cylinder_force_n=pa * meas.area_a_m2 - pb * meas.area_b_m2, extra={})
    return m, s


def split_effects(summary, lib):
    """The split's accepted effects: [(candidate, theta)] of the mechanics channel, {key: value} of the hydraulic."""
    by_name = {c.name: c for c in lib}
    mech, hyd = [], {}
    for e in summary['effects_added']:
        if e['category'] == 'unexplained':
            continue
        if e['channel'] == 'mechanics':
            c = by_name[e['name']]
            mech.append((c, np.array([e['parameters'][k] for k in c.param_names], dtype=float)))
        elif e.get('actuator_model') == 'hydraulic':
            hyd.update(e['parameters'])
    return mech, hyd


def phases_of(preps, residuals):
    """RMS [N] of the residuals (per recording, over its fit mask) by phase."""
    r = np.concatenate(residuals)
    ph = np.concatenate([p.phase[p.mask] for p in preps])
    return {k: v['rms_n'] for k, v in by_phase(r, ph).items()}


def mech_rms(preps, spec, effects):
    return rms(np.concatenate([(p.force_n - cand_mod.model_force(p, spec, 'mechanics', effects))[p.mask]
                               for p in preps]))


def floor_of_split(split_dir: Path, seed: int = 0, log=print, ideal: bool = False) -> dict:
    s = json.loads((split_dir / 'summary.json').read_text())
    model = (split_dir / 'fitted_model.json').resolve()
    spec = MachineSpec.load()
    settings = ValidationSettings()
    lib = cand_mod.library(spec)
    mech, hyd = split_effects(s, lib)
    rng = np.random.default_rng(seed)
    made = {}
    for rec in s['recordings'] + s['holdout_recordings']:
        meas = load_measurement(must_show4.MEASUREMENTS / f'{rec}.csv', spec)
        m, sens = synthetic(meas, model, rng, ideal)
        made[rec] = (prepare(m, spec, settings.savgol_window_s), sens)
        log(f'noise_floor: {split_dir.name} {rec}: synthetic{" (ideal sensors)" if ideal else ""}, position noise {sens["position"]["noise_m"] * 1e6:.1f} um, '
            f'p_A / p_B noise {sens["p_a"]["noise_bar"]:.3f} / {sens["p_b"]["noise_bar"]:.3f} bar')
    fit_p = [made[r][0] for r in s['recordings']]
    hold_p = [made[r][0] for r in s['holdout_recordings']]
    res = cand_mod.fit(fit_p, spec, 'mechanics', mech, decimation=settings.fit_decimation, uncertainty=False)
    mech_fit = list(zip([c for c, _ in mech], res.thetas))
    theta_h, names, *_ = hydraulic_channel.joint_fit(fit_p, spec, hyd, criterion=settings.hydraulic_refit_criterion)
    measured = {}                    # the same figures of the measured held-out recordings, the split's values
    if not ideal:
        real = [prepare(load_measurement(must_show4.MEASUREMENTS / f'{r}.csv', spec), spec, settings.savgol_window_s)
                for r in s['holdout_recordings']]
        measured = {'mechanics_n': mech_rms(real, spec, mech),
                    'mechanics_by_phase_n': phases_of(real, [(p.force_n - cand_mod.model_force(
                        p, spec, 'mechanics', mech))[p.mask] for p in real]),
                    'actuator_hydraulic_n': hydraulic_channel.figures(real, spec, hyd)['force_rms_n'],
                    'actuator_hydraulic_by_phase_n': phases_of(real, [hydraulic_channel.recording_residuals(
                        p, spec, hyd)[0] for p in real])}
    out = {'split': split_dir.name, 'measured_holdout': measured, 'fit': s['recordings'], 'holdout': s['holdout_recordings'], 'seed': seed,
           'model': str(model), 'sensors_applied': not ideal,
           'sensors': {r: made[r][1] for r in made},
           'mechanics': {
               'holdout_floor_n': mech_rms(hold_p, spec, mech_fit),
               'holdout_generating_values_n': mech_rms(hold_p, spec, mech),
               'fit_floor_n': mech_rms(fit_p, spec, mech_fit),
               'holdout_floor_by_phase_n': phases_of(hold_p, [(p.force_n - cand_mod.model_force(
                   p, spec, 'mechanics', mech_fit))[p.mask] for p in hold_p]),
               'refitted': {c.name: c.params_dict(th) for c, th in mech_fit},
               'generating': {c.name: c.params_dict(th) for c, th in mech}},
           'actuator_hydraulic': {
               'holdout_floor_n': hydraulic_channel.figures(hold_p, spec, theta_h)['force_rms_n'],
               'holdout_generating_values_n': hydraulic_channel.figures(hold_p, spec, hyd)['force_rms_n'],
               'holdout_floor_pressure_bar': hydraulic_channel.figures(hold_p, spec, theta_h),
               'fit_floor_n': hydraulic_channel.figures(fit_p, spec, theta_h)['force_rms_n'],
               'holdout_floor_by_phase_n': phases_of(hold_p, [hydraulic_channel.recording_residuals(
                   p, spec, theta_h)[0] for p in hold_p]),
               'refitted': theta_h, 'generating': hyd}}
    log(f"noise_floor: {split_dir.name}{' (ideal sensors)' if ideal else ''}: held-out floor mechanics {out['mechanics']['holdout_floor_n']:.0f} N "
        f"(generating values {out['mechanics']['holdout_generating_values_n']:.0f} N), actuator "
        f"{out['actuator_hydraulic']['holdout_floor_n']:.0f} N "
        f"(generating values {out['actuator_hydraulic']['holdout_generating_values_n']:.0f} N)")
    return out


def floors(reports: Path, seed: int = 0, log=print) -> dict:
    """Per split: the floor with the sidecars' sensors, and the same without any sensor (ideal: the part of the
    floor that is the analysis's replay / inverse model against the plant, not the sensors)."""
    t0 = time.perf_counter()
    out = {name: floor_of_split(reports / f'split_{name}', seed, log) for name in ('A', 'B')}
    out['ideal_sensors'] = {name: floor_of_split(reports / f'split_{name}', seed, log, ideal=True)
                            for name in ('A', 'B')}
    out['wall_s'] = time.perf_counter() - t0
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--reports', type=Path, default=Path('reports/validation_current'))
    ap.add_argument('--seed', type=int, default=0)
    a = ap.parse_args(argv)
    out = floors(a.reports, a.seed, log=lambda m: print(m, file=sys.stderr, flush=True))
    print(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == '__main__':
    sys.exit(main())
