"""The validation loop: residual -> candidate effects -> rank on held-out data -> add the best -> refit -> repeat.

Per iteration, every candidate not yet in the model is scored by leave-one-recording-out cross-validation
over the fit recordings (the whole current model of its channel refitted with the candidate on the other
recordings, evaluated on the left-out one): gain = 1 - SSE_cv(new) / SSE_cv(current), minus a BIC-like
penalty k ln(N_eff) / N_eff per extra parameter. The best candidate is added only when its penalised gain
exceeds `min_relative_gain` and (with --holdout) it does not increase the held-out error. The loop stops
when both channels are white, nothing gains enough, or `max_effects` is reached. A non-white residual
that no candidate explains is reported as an `unexplained` entry (with where it lives).
With one fit recording the CV falls back to in-sample SSE with the same penalty.
"""
from __future__ import annotations

import datetime
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import candidates as cand_mod
from .errors import AnalysisError, FitError
from .measurement import Measurement, check_excitation, check_same_machine, load_measurement
from .params import DEFAULTS
from .residuals import by_phase, by_position, channel_summary, prepare, regressor_correlations, rms, whiteness

CHANNELS = ('mechanics', 'actuator')


def print_to_stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class ValidationSettings:
    min_relative_gain: float = DEFAULTS['min_relative_gain']
    max_effects: int = DEFAULTS['max_effects']
    bic_weight: float = DEFAULTS['bic_weight']
    savgol_window_s: float = 0.051
    whiteness_decimation: int = 50
    whiteness_max_lag: int = 20
    whiteness_fraction: float = 0.1
    fit_decimation: int = 5
    negligible_nrmse: float = 0.02      # a residual below 2 % of the force variation counts as explained
    hydraulic_channel: bool = True      # also fit the HydraulicActuator on the actuator channel

    def __post_init__(self):
        if not 0.0 <= self.min_relative_gain < 1.0:
            raise AnalysisError(f'min_relative_gain must be in [0, 1), got {self.min_relative_gain}')
        if not 1 <= self.max_effects <= 16:
            raise AnalysisError(f'max_effects must be in 1..16, got {self.max_effects}')
        if self.fit_decimation < 1 or self.whiteness_decimation < 1:
            raise AnalysisError('decimations must be >= 1')


def _load(recs, spec):
    out = []
    for r in recs:
        out.append(r if isinstance(r, Measurement) else load_measurement(r, spec))
    return out


def _sse(preps, spec, channel, effects):
    s = 0.0
    for p in preps:
        r = (p.force_n - cand_mod.model_force(p, spec, channel, effects))[p.mask]
        s += float(r @ r)
    return s


def _n(preps):
    return sum(int(p.mask.sum()) for p in preps)


def _refit(preps, spec, channel, effects, dec):
    if not effects:
        return [], None
    res = cand_mod.fit(preps, spec, channel, effects, decimation=dec)
    return list(zip([c for c, _ in effects], res.thetas)), res


def _cv_sse(preps, spec, channel, effects, dec):
    """Leave-one-recording-out SSE of the model `effects` (refit per fold); in-sample when one recording."""
    if not effects:
        return _sse(preps, spec, channel, [])
    if len(preps) < 2:
        eff, _ = _refit(preps, spec, channel, effects, dec)
        return _sse(preps, spec, channel, eff)
    total = 0.0
    for i, p in enumerate(preps):
        others = preps[:i] + preps[i + 1:]
        eff, _ = _refit(others, spec, channel, effects, dec)
        total += _sse([p], spec, channel, eff)
    return total


def _channel_residuals(preps, spec, channel, effects):
    return {p.recording_id: p.force_n - cand_mod.model_force(p, spec, channel, effects) for p in preps}


def _where(preps, res_by_rec):
    """Where the residual lives: the phase and the position bin with the largest RMS."""
    r = np.concatenate([res_by_rec[p.recording_id][p.mask] for p in preps])
    ph = np.concatenate([p.phase[p.mask] for p in preps])
    q = np.concatenate([p.q_m[p.mask] for p in preps])
    phases = by_phase(r, ph)
    pos = by_position(r, q)
    worst_phase = max(phases, key=lambda k: phases[k]['rms_n'])
    rms_bins = [x if x is not None else -1.0 for x in pos['rms_n']]
    i = int(np.argmax(rms_bins))
    return {'phase': worst_phase, 'phase_rms_n': phases[worst_phase]['rms_n'],
            'position_m': [pos['edges_m'][i], pos['edges_m'][i + 1]], 'position_rms_n': rms_bins[i],
            'by_phase': phases}


def _fin(x):
    """float, or None when not finite (JSON has no inf: a parameter the data do not determine)."""
    return float(x) if math.isfinite(float(x)) else None


def _ci(c, theta, se):
    return {n: ([float(t - 1.96 * s), float(t + 1.96 * s)] if math.isfinite(s) else None)
            for n, t, s in zip(c.param_names, theta, se)}


def run_validation(recordings, holdout=(), report_dir=None, log=print_to_stderr, spec=None,
                   settings: ValidationSettings | None = None, model_out=None, command: str | None = None,
                   spec_path=None, library=None) -> dict:
    """Run the loop on `recordings` (CSV paths or Measurement objects), score on `holdout`, write the report.

    Returns the contract's validation summary (plus extra keys). KeyboardInterrupt stops the loop; what
    was finished is summarised and written (`interrupted: true`).
    """
    from clamp_plant.spec import MachineSpec, default_spec_path

    settings = settings or ValidationSettings()
    spec_path = spec_path or default_spec_path()
    spec = spec if spec is not None else MachineSpec.load(spec_path)
    fit_m = _load(recordings, spec)
    hold_m = _load(holdout or (), spec)
    if not fit_m:
        raise AnalysisError('validation needs at least one recording')
    machine_id = check_same_machine(fit_m + hold_m)        # one machine per fit
    excitations = {m.recording_id: check_excitation(m) for m in fit_m + hold_m}
    log(f'validate: {len(fit_m)} fit recording(s) {[m.recording_id for m in fit_m]}, '
        f'{len(hold_m)} held out {[m.recording_id for m in hold_m]}')
    preps = [prepare(m, spec, settings.savgol_window_s) for m in fit_m]
    hpreps = [prepare(m, spec, settings.savgol_window_s) for m in hold_m]
    lib = library if library is not None else cand_mod.library(spec)
    dec = settings.fit_decimation
    wkw = dict(max_lag=settings.whiteness_max_lag, decimation=settings.whiteness_decimation,
               fraction=settings.whiteness_fraction)

    model = {ch: [] for ch in CHANNELS}             # accepted (candidate, theta)
    fits = {}                                       # candidate name -> FitResult (last refit)
    base = {ch: channel_summary(preps, _channel_residuals(preps, spec, ch, []), ch, **wkw) for ch in CHANNELS}
    hbase = {ch: (channel_summary(hpreps, _channel_residuals(hpreps, spec, ch, []), ch, **wkw) if hpreps else None)
             for ch in CHANNELS}
    for ch in CHANNELS:
        log(f'baseline {ch}: RMS {base[ch]["rms_n"]:.4g} N, NRMSE {base[ch]["nrmse"]:.3f}, '
            f'white {base[ch]["white"]}' + (f'; held out RMS {hbase[ch]["rms_n"]:.4g} N' if hpreps else ''))
    cur_cv = {ch: _sse(preps, spec, ch, []) for ch in CHANNELS}
    cur_hold = {ch: (_sse(hpreps, spec, ch, []) if hpreps else None) for ch in CHANNELS}
    added = []
    rejected = []
    ranking_log = []
    interrupted = False
    n_tot = _n(preps)
    try:
        while len(added) < settings.max_effects:
            white_now = {}
            for ch in CHANNELS:
                cs = channel_summary(preps, _channel_residuals(preps, spec, ch, model[ch]), ch, **wkw)
                white_now[ch] = cs['white'] or cs['nrmse'] < settings.negligible_nrmse
            if all(white_now.values()):
                log('residuals of both channels are white: stop')
                break
            used = {c.name for ch in CHANNELS for c, _ in model[ch]} | set(rejected)
            scores = []
            for c in lib:
                if c.name in used:           # a 'white' channel is still scored: the gain threshold decides
                    continue
                trial = model[c.channel] + [(c, np.asarray(c.x0, dtype=float))]
                try:
                    sse = _cv_sse(preps, spec, c.channel, trial, dec)
                except (FitError, ValueError, FloatingPointError) as exc:
                    log(f'  {c.name}: fit failed ({exc})')
                    continue
                gain = 1.0 - sse / cur_cv[c.channel] if cur_cv[c.channel] > 0 else 0.0
                n_eff = max(10.0, n_tot / max(1, settings.whiteness_decimation))
                pen = settings.bic_weight * c.n_params * math.log(n_eff) / n_eff
                scores.append((gain - pen, gain, c, sse))
                log(f'  candidate {c.name:22s} ({c.channel:9s}) CV gain {gain:+.4f}  penalised {gain - pen:+.4f}')
            scores.sort(key=lambda s: -s[0])
            ranking_log.append([{'name': c.name, 'category': c.category, 'channel': c.channel,
                                 'cv_gain': float(g), 'penalised_gain': float(s)} for s, g, c, _ in scores])
            accepted = None
            for s, g, c, sse in scores:
                if s < settings.min_relative_gain:
                    break
                eff, res = _refit(preps, spec, c.channel, model[c.channel] + [(c, np.asarray(c.x0, float))], dec)
                if hpreps:
                    hs = _sse(hpreps, spec, c.channel, eff)
                    if hs >= cur_hold[c.channel]:
                        log(f'  {c.name}: improves CV but not the held-out error: rejected')
                        rejected.append(c.name)
                        continue
                    cur_hold[c.channel] = hs
                accepted = (c, eff, res, sse)
                break
            if accepted is None:
                log('no candidate improves the held-out error enough: stop')
                break
            c, eff, res, sse = accepted
            model[c.channel] = eff
            cur_cv[c.channel] = sse
            for (ce, _), th, se in zip(eff, res.thetas, res.stderr):
                fits[ce.name] = (th, se)
            th, se = fits[c.name]
            summ = {ch: channel_summary(preps, _channel_residuals(preps, spec, ch, model[ch]), ch, **wkw)
                    for ch in CHANNELS}
            hsum = ({ch: channel_summary(hpreps, _channel_residuals(hpreps, spec, ch, model[ch]), ch, **wkw)
                     for ch in CHANNELS} if hpreps else None)
            prev_ch = [a for a in added if a['channel'] == c.channel]
            ref = (hbase if hpreps else base)[c.channel]['rms_n']
            before = prev_ch[-1]['_rms'] if prev_ch else ref
            after = (hsum if hpreps else summ)[c.channel]['rms_n']
            entry = {'name': c.name, 'category': c.category, 'channel': c.channel,
                     'parameters': c.params_dict(th),
                     'stderr': {n: _fin(s) for n, s in zip(c.param_names, se)},
                     'ci95': _ci(c, th, se),
                     'units': dict(zip(c.param_names, c.units)),
                     'rms_force_residual_n': summ['mechanics']['rms_n'],
                     'rms_residual_n': summ[c.channel]['rms_n'],
                     'rms_holdout_residual_n': hsum[c.channel]['rms_n'] if hsum else None,
                     'explained_fraction': float((before ** 2 - after ** 2) / ref ** 2) if ref > 0 else 0.0,
                     '_rms': after}
            added.append(entry)
            log(f'added {c.name} ({c.category}, {c.channel}): ' +
                ', '.join(f'{k} = {v:.4g} +- ' + (f'{1.96 * entry["stderr"][k]:.2g}' if entry['stderr'][k] is not None
                                                   else 'undetermined') for k, v in entry['parameters'].items())
                + f'; RMS {entry["rms_residual_n"]:.4g} N' +
                (f', held out {entry["rms_holdout_residual_n"]:.4g} N' if hsum else ''))
            # refit the other channel's effects is not needed (channels are independent)
    except KeyboardInterrupt:
        interrupted = True
        log('interrupted: summarising what was finished')

    final = {ch: channel_summary(preps, _channel_residuals(preps, spec, ch, model[ch]), ch, **wkw) for ch in CHANNELS}
    hfinal = ({ch: channel_summary(hpreps, _channel_residuals(hpreps, spec, ch, model[ch]), ch, **wkw)
               for ch in CHANNELS} if hpreps else None)
    for ch in CHANNELS:
        if not final[ch]['white'] and final[ch]['nrmse'] >= settings.negligible_nrmse:
            where = _where(preps, _channel_residuals(preps, spec, ch, model[ch]))
            added.append({'name': f'unexplained_{ch}', 'category': 'unexplained', 'channel': ch,
                          'parameters': {'dominant_phase': where['phase'], 'phase_rms_n': where['phase_rms_n'],
                                         'dominant_position_m': where['position_m'],
                                         'position_rms_n': where['position_rms_n']},
                          'rms_force_residual_n': final['mechanics']['rms_n'],
                          'rms_residual_n': final[ch]['rms_n'], 'explained_fraction': 0.0,
                          'actuator_model': 'thesis' if ch == 'actuator' else None})
    final_thetas = {c.name: (c, th) for ch in CHANNELS for c, th in model[ch]}
    for a in added:
        a.pop('_rms', None)
        if a['name'] in final_thetas:        # the parameters the model ends with (the model file's), not
            c, th = final_thetas[a['name']]  # those of the iteration that added the effect
            a['parameters_when_added'] = a['parameters']
            a['parameters'] = c.params_dict(th)
            se = fits[c.name][1]
            a['stderr'] = {n: _fin(x) for n, x in zip(c.param_names, se)}
            a['ci95'] = _ci(c, th, se)
            a['actuator_model'] = 'thesis' if a['channel'] == 'actuator' else None
    summary = {
        'baseline': {'rms_force_residual_n': base['mechanics']['rms_n'], 'nrmse': base['mechanics']['nrmse']},
        'effects_added': added,
        'final': {'rms_force_residual_n': final['mechanics']['rms_n'], 'nrmse': final['mechanics']['nrmse'],
                  'residual_white': bool(final['mechanics']['white'])},
        'channels': {ch: {'before': base[ch]['rms_n'], 'after': final[ch]['rms_n'], 'unit': 'N',
                          'nrmse_before': base[ch]['nrmse'], 'nrmse_after': final[ch]['nrmse'],
                          'white_after': final[ch]['white']} for ch in CHANNELS},
        'recordings': [m.recording_id for m in fit_m],
        'holdout_recordings': [m.recording_id for m in hold_m],
        'ranking': ranking_log,
        'rejected': rejected,
        'interrupted': interrupted,
        'machine_id': machine_id,
        'excitation': excitations,
    }
    if hpreps:
        summary['holdout'] = {'rms_force_residual_before_n': hbase['mechanics']['rms_n'],
                              'rms_force_residual_after_n': hfinal['mechanics']['rms_n']}
        summary['holdout_channels'] = {ch: {'before': hbase[ch]['rms_n'], 'after': hfinal[ch]['rms_n'],
                                            'unit': 'N'} for ch in CHANNELS}
        for ch in CHANNELS:
            summary['channels'][ch]['holdout_before'] = hbase[ch]['rms_n']
            summary['channels'][ch]['holdout_after'] = hfinal[ch]['rms_n']
    summary['diagnostics'] = {p.recording_id: {
        ch: {'by_phase': by_phase(r[p.mask], p.phase[p.mask]),
             'correlations': regressor_correlations(p, r)}
        for ch, r in ((ch, p.force_n - cand_mod.model_force(p, spec, ch, [])) for ch in CHANNELS)}
        for p in preps + hpreps}
    log(f'mechanics RMS {base["mechanics"]["rms_n"]:.4g} -> {final["mechanics"]["rms_n"]:.4g} N'
        + (f'; held out {hbase["mechanics"]["rms_n"]:.4g} -> {hfinal["mechanics"]["rms_n"]:.4g} N' if hpreps else ''))
    log(f'actuator  RMS {base["actuator"]["rms_n"]:.4g} -> {final["actuator"]["rms_n"]:.4g} N'
        + (f'; held out {hbase["actuator"]["rms_n"]:.4g} -> {hfinal["actuator"]["rms_n"]:.4g} N' if hpreps else ''))

    effects_for_file = []
    for ch in CHANNELS:
        for c, th in model[ch]:
            e = c.to_effect(th, fit_m[0].mold_mass_kg, spec)
            se = fits[c.name][1]
            effects_for_file.append({'name': c.name, 'category': c.category, 'channel': ch,
                                     'class': e.get('class'), 'parameters': e.get('parameters', {}),
                                     'fitted_parameters': c.params_dict(th),
                                     'uncertainty': {n: _fin(s) for n, s in zip(c.param_names, se)},
                                     **({'spec_changes': e['spec_changes']} if 'spec_changes' in e else {}),
                                     **{k: e[k] for k in ('weight_proportional', 'actuator_parameters') if k in e}})
    if settings.hydraulic_channel and not interrupted and all(p.p_a_pa is not None for p in preps + hpreps):
        _hydraulic_stage(summary, effects_for_file, preps, hpreps, spec, log)
    summary['fitted_effects'] = effects_for_file
    provenance = {'recordings': [m.path for m in fit_m], 'holdout': [m.path for m in hold_m],
                  'command': command or 'clamp_analysis.validate.run_validation',
                  'date': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
                  'interrupted': bool(summary['interrupted']), 'complete': not summary['interrupted'],
                  'machine_id': machine_id or ''}      # the recordings' machine (a tuned file checks it)
    summary['complete'] = not summary['interrupted']
    if report_dir is not None:
        report_dir = Path(report_dir)
        report_dir.mkdir(parents=True, exist_ok=True)
        if model_out is None:
            model_out = report_dir / 'fitted_model.json'
        try:
            from . import report
            report.write_plots(report_dir, preps, hpreps, spec, model, log=log,
                               actuator_headline=summary['channels']['actuator'].get('model', 'thesis'))
        except Exception as exc:     # plots are a convenience; never lose the summary for them
            log(f'plots failed: {exc}')
    if model_out is not None:
        from clamp_plant.model_file import save_fitted_model
        save_fitted_model(model_out, spec_path, effects_for_file, provenance)
        summary['model_file'] = str(model_out)
        log(f'fitted model written to {model_out}')
    if report_dir is not None:
        (Path(report_dir) / 'summary.json').write_text(json.dumps(summary, indent=2, default=_json_default))
        log(f'report written to {report_dir}')
    return json.loads(json.dumps(summary, default=_json_default))


def _hydraulic_stage(summary, effects_for_file, preps, hpreps, spec, log):
    """Actuator channel with the plant's HydraulicActuator replayed on the measured motion and valve
    command (clamp_analysis.hydraulic_channel; recordings with chamber pressures only): its parameters are selected on the held-out error (or the
    fit error without hold-out). The actuator channel's `after` is the better of the two actuator models;
    the thesis-actuator figures stay under `actuator_thesis`."""
    from . import hydraulic_channel
    try:
        res = hydraulic_channel.search(preps, hpreps, spec, log=log)
    except KeyboardInterrupt:
        log('hydraulic channel interrupted; the thesis-actuator channel stands')
        summary['interrupted'] = True
        return
    effects_for_file.extend(hydraulic_channel.model_file_entries(res))
    ch = summary['channels']
    ch['actuator_thesis'] = dict(ch['actuator'])
    hyd = {'unit': 'N', 'model': 'hydraulic', 'before': ch['actuator']['before'],
           'after': res['final']['fit_rms_n'], 'untuned_hydraulic': res['baseline']['fit_rms_n']}
    if hpreps:
        hyd.update(holdout_before=ch['actuator'].get('holdout_before'), holdout_after=res['final']['holdout_rms_n'])
    if hyd['after'] < ch['actuator']['after']:
        ch['actuator'] = hyd
        # the headline actuator figure is the hydraulic model's: effects_added lists its effects (the model
        # file's parameters), each with `actuator_model`; the thesis-actuator ones stay, tagged 'thesis'
        base_rms = summary['final']['rms_force_residual_n']
        ref = hyd['before'] if hyd['before'] else 0.0
        before = res['baseline']['fit_rms_n']
        for e in res['effects']:
            after = e['rms_residual_n']
            summary['effects_added'].append({**e, 'actuator_model': 'hydraulic', 'rms_force_residual_n': base_rms,
                                             'explained_fraction': float((before ** 2 - after ** 2) / ref ** 2)
                                             if ref > 0 else 0.0})
            before = after
    summary['hydraulic_effects'] = res['effects']
    log(f'actuator (hydraulic) RMS {res["baseline"]["fit_rms_n"]:.4g} -> {res["final"]["fit_rms_n"]:.4g} N'
        + (f'; held out {res["baseline"]["holdout_rms_n"]:.4g} -> {res["final"]["holdout_rms_n"]:.4g} N' if hpreps else ''))


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f'not JSON serialisable: {type(o).__name__}')
