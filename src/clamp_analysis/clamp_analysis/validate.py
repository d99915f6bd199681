"""The validation loop: residual -> candidate effects -> rank on held-out data -> add the best -> refit -> repeat.

Per iteration, every candidate not yet in the model is scored by leave-one-recording-out cross-validation
over the fit recordings (the whole current model of its channel refitted with the candidate on the other
recordings, evaluated on the left-out one): gain = 1 - SSE_cv(new) / SSE_cv(current). Candidates are ranked
by the gain net of its parameters' cost, gain - k (min_relative_gain + pen) with the BIC-like penalty
pen = ln(N_eff) / N_eff; the best one is added when that is >= 0 (its gain per added parameter, gain / k - pen,
clears `min_relative_gain`) and (with --holdout) it does not increase the held-out error.
After the loop every accepted effect of a channel is refitted jointly; `joint` reports the covariance and
correlation matrix of all parameters of both channels and names the pairs that trade off. The loop stops
when both channels' residuals are negligible, nothing gains enough, or `max_effects` (per channel) is reached. A non-white residual
that no candidate explains is reported as an `unexplained` entry (with where it lives).
With one fit recording the CV falls back to in-sample SSE with the same penalty.
"""
from __future__ import annotations

import datetime
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import candidates as cand_mod
from .errors import AnalysisError, FitError
from .measurement import Measurement, check_excitation, check_same_machine, load_measurement
from .params import DEFAULTS
from .residuals import (by_phase, by_position, channel_summary, prepare, regressor_correlations, requantised, rms,
                        whiteness)

CHANNELS = ('mechanics', 'actuator')


def print_to_stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Stopwatch:
    """Wall time per stage of the loop: `lap(name)` books the time since the previous lap under `name`
    (summed when repeated) and prints a progress line."""

    def __init__(self, log):
        self.log = log
        self.t0 = self.t = time.perf_counter()
        self.c0 = self.c = time.process_time()     # CPU time of this process: the cost on a shared host
        self.stages = {}
        self.stages_cpu = {}

    def lap(self, name):
        now, cpu = time.perf_counter(), time.process_time()
        self.stages[name] = self.stages.get(name, 0.0) + now - self.t
        self.stages_cpu[name] = self.stages_cpu.get(name, 0.0) + cpu - self.c
        self.log(f'[stage] {name}: {now - self.t:.2f} s, cpu {cpu - self.c:.2f} s (total {now - self.t0:.1f} s)')
        self.t, self.c = now, cpu

    def summary(self):
        return {'stages_s': dict(self.stages), 'total_s': time.perf_counter() - self.t0,
                'stages_cpu_s': dict(self.stages_cpu), 'total_cpu_s': time.process_time() - self.c0}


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
    # a final residual this many times the recordings' own quantisation floor (residuals.requantised) is reported
    # as unexplained even when the whiteness test passes it (None: the whiteness test alone). The 20 Hz whiteness
    # test is blind to a 4.6-4.9 Hz burst (its autocorrelation ~0 at odd lags: 2 of 20 lags outside the band, within
    # the 10 % allowed); over the recovery study's machines the ratio is <= 1.11 on the null machines, <= 1.66 on the
    # library ones after their fit, >= 2.68 with the outside-library ripple (reports/validation_recovery/floor_ratios.md)
    unexplained_floor_ratio: float | None = 2.0
    hydraulic_channel: bool = True      # also fit the HydraulicActuator on the actuator channel
    # what the hydraulic channel's candidate search and joint refit compare (hydraulic_channel.CRITERIA): the
    # chamber pressures p_A, p_B (output error; the force confounds the supply droop with the changeover)
    hydraulic_search_criterion: str = 'pressures'
    hydraulic_refit_criterion: str = 'pressures'
    # the hydraulic search does not try again a candidate whose held-out gain was below -this in a round
    # (hydraulic_channel.search's drop_loss; None: every candidate every round). On M01-M05 the selection and every
    # fitted value are those of trying all (docs/validation.md, Speed)
    hydraulic_drop_loss: float | None = 0.05

    def __post_init__(self):
        if not 0.0 <= self.min_relative_gain < 1.0:
            raise AnalysisError(f'min_relative_gain must be in [0, 1), got {self.min_relative_gain}')
        if not 1 <= self.max_effects <= 16:
            raise AnalysisError(f'max_effects must be in 1..16, got {self.max_effects}')
        if self.unexplained_floor_ratio is not None and not self.unexplained_floor_ratio > 0.0:
            raise AnalysisError(f'unexplained_floor_ratio must be None or > 0, got {self.unexplained_floor_ratio}')
        if self.fit_decimation < 1 or self.whiteness_decimation < 1:
            raise AnalysisError('decimations must be >= 1')
        if self.hydraulic_drop_loss is not None and not self.hydraulic_drop_loss >= 0.0:
            raise AnalysisError(f'hydraulic_drop_loss must be None or >= 0, got {self.hydraulic_drop_loss}')
        for c in (self.hydraulic_search_criterion, self.hydraulic_refit_criterion):
            if c not in ('pressures', 'force'):      # hydraulic_channel.CRITERIA
                raise AnalysisError(f"hydraulic criterion must be 'pressures' or 'force', got {c!r}")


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


def _refit(preps, spec, channel, effects, dec, uncertainty=True):
    if not effects:
        return [], None
    res = cand_mod.fit(preps, spec, channel, effects, decimation=dec, uncertainty=uncertainty)
    return list(zip([c for c, _ in effects], res.thetas)), res


def _cv_sse(preps, spec, channel, effects, dec):
    """Leave-one-recording-out SSE of the model `effects` (refit per fold); in-sample when one recording."""
    if not effects:
        return _sse(preps, spec, channel, [])
    if len(preps) < 2:
        eff, _ = _refit(preps, spec, channel, effects, dec, uncertainty=False)
        return _sse(preps, spec, channel, eff)
    total = 0.0
    for i, p in enumerate(preps):
        others = preps[:i] + preps[i + 1:]
        eff, _ = _refit(others, spec, channel, effects, dec, uncertainty=False)   # the values only
        total += _sse([p], spec, channel, eff)
    return total


def _simplify(preps, spec, channel, effects, lib, dec, settings, n_tot, log):
    """After the greedy loop: an accepted supermodel or a pair of look-alikes is replaced by the simpler model
    (`candidates.REDUCTIONS`: Stribeck -> Coulomb friction of the crosshead; a stretch of friction on both
    bodies' coordinates -> the one on either body) when its cross-validated gain over that simpler model
    (refitted) does not pay for its extra parameters (the acceptance rule: k (min_relative_gain + pen)).
    A greedy loop adds effects against a model that still lacks the later ones, so a Stribeck peak can stand in
    for a mass error not yet added, and the second stretch takes half of one patch once the rest is refitted.
    Returns (effects, [{'replaced', 'by', 'cv_gain_over_simpler', 'cost'}])."""
    n_eff = max(10.0, n_tot / max(1, settings.whiteness_decimation))
    pen = settings.bic_weight * math.log(n_eff) / n_eff
    by_name = {c.name: c for c in lib}
    done = []
    changed = True
    while changed:
        changed = False
        names = [c.name for c, _ in effects]
        full = None
        best = None
        for old, new in cand_mod.REDUCTIONS:
            if not all(o in names for o in old) or new not in by_name or by_name[new].channel != channel:
                continue
            keep = [(c, th) for c, th in effects if c.name not in old]
            if new in old or new in names:   # -> a member of the pair / the simpler model already accepted
                repl = [(c, th) for c, th in effects if c.name == new and c.name in old]
            else:
                repl = [(by_name[new], np.asarray(by_name[new].x0, dtype=float))]
            simpler = keep + repl
            k_extra = sum(c.n_params for c, _ in effects) - sum(c.n_params for c, _ in simpler)
            if full is None:
                full = _cv_sse(preps, spec, channel, effects, dec)
            try:
                sse = _cv_sse(preps, spec, channel, simpler, dec)
            except (FitError, ValueError, FloatingPointError):
                continue
            gain = 1.0 - full / sse if sse > 0 else 0.0
            net = gain - k_extra * (settings.min_relative_gain + pen)
            if net < 0.0 and (best is None or net < best[0]):
                best = (net, old, new, simpler, gain, k_extra)
        if best is not None:
            net, old, new, simpler, gain, k_extra = best
            log(f'simplified ({channel}): {" + ".join(old)} -> {new} (CV gain of the larger model {gain:+.4f} '
                f'does not pay for its {k_extra} extra parameters)')
            eff, _ = _refit(preps, spec, channel, simpler, dec)
            effects = eff
            done.append({'replaced': list(old), 'by': new, 'cv_gain_over_simpler': float(gain),
                         'cost': float(k_extra * (settings.min_relative_gain + pen))})
            changed = True
    return effects, done


def _prune(preps, spec, channel, effects, dec, settings, n_tot, log):
    """Backward elimination after the greedy loop: an accepted effect whose cross-validated gain in the final
    model (against the model without it, refitted) no longer pays for its parameters (the acceptance rule)
    is dropped, one at a time, the weakest first, until every remaining effect pays."""
    gone = []
    n_eff = max(10.0, n_tot / max(1, settings.whiteness_decimation))
    pen = settings.bic_weight * math.log(n_eff) / n_eff
    while len(effects) > 1:
        full = _cv_sse(preps, spec, channel, effects, dec)
        worst = None
        for i, (c, _) in enumerate(effects):
            rest = effects[:i] + effects[i + 1:]
            sse = _cv_sse(preps, spec, channel, rest, dec)
            net = (1.0 - full / sse if sse > 0 else 0.0) - c.n_params * (settings.min_relative_gain + pen)
            if worst is None or net < worst[0]:
                worst = (net, i, c)
        net, i, c = worst
        if net >= 0.0:
            break
        log(f'pruned {c.name} ({channel}): in the final model its CV gain no longer pays for its parameters '
            f'(net {net:+.4f})')
        gone.append(c.name)
        effects = effects[:i] + effects[i + 1:]
    return effects, gone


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
    # when: the time bin (from each recording's start, 12 bins over the longest) with the largest RMS
    t = np.concatenate([(p.t_s - p.t_s[0])[p.mask] for p in preps])
    t_edges = np.linspace(0.0, float(np.max(t)) + 1e-9, 13)
    tb = np.clip(np.digitize(t, t_edges) - 1, 0, 11)
    t_rms = [rms(r[tb == b]) if np.any(tb == b) else -1.0 for b in range(12)]
    k = int(np.argmax(t_rms))
    return {'phase': worst_phase, 'phase_rms_n': phases[worst_phase]['rms_n'],
            'position_m': [pos['edges_m'][i], pos['edges_m'][i + 1]], 'position_rms_n': rms_bins[i],
            'time_s': [float(t_edges[k]), float(t_edges[k + 1])], 'time_rms_n': float(t_rms[k]),
            'by_phase': phases}


def _quantisation_floor(fit_m, preps, spec, model, settings) -> dict:
    """Per channel, the RMS residual [N] that one more draw of the recordings' quantisation error makes through the
    conditioning and the final model (residuals.requantised, recording i with seed i): the fit recordings' own noise
    floor, against which `unexplained` judges a residual the whiteness test passes. {} when switched off."""
    if settings.unexplained_floor_ratio is None:
        return {}
    qpreps = [prepare(requantised(m, seed=i), spec, settings.savgol_window_s) for i, m in enumerate(fit_m)]
    out = {}
    for ch in CHANNELS:
        r0 = _channel_residuals(preps, spec, ch, model[ch])
        r1 = _channel_residuals(qpreps, spec, ch, model[ch])
        out[ch] = rms(np.concatenate([(r1[p.recording_id] - r0[p.recording_id])[p.mask] for p in preps]))
    return out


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

    from .blas_threads import limit_blas_threads
    limit_blas_threads(1)          # small matrices on a shared machine: one BLAS thread (blas_threads.py)
    settings = settings or ValidationSettings()
    sw = Stopwatch(log)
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
    sw.lap('load and condition')
    lib = library if library is not None else cand_mod.library(spec)
    dec = settings.fit_decimation
    wkw = dict(max_lag=settings.whiteness_max_lag, decimation=settings.whiteness_decimation,
               fraction=settings.whiteness_fraction)

    model = {ch: [] for ch in CHANNELS}             # accepted (candidate, theta)
    fits = {}                                       # candidate name -> (theta, stderr) of the last refit
    chan_fit = {}                                   # channel -> FitResult of its last joint refit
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
    sw.lap('baseline')
    try:
        while any(len(model[ch]) < settings.max_effects for ch in CHANNELS):    # max_effects per channel
            # stop early only when both residuals are negligible; a residual that merely passes the whiteness
            # test is scored on (the gain threshold decides): decimated to 20 Hz, a 2 s stroke leaves ~40
            # samples, whose 99 % band (+-0.41) passes a 9 kN residual of a missed mass error as 'white'
            negligible = {}
            for ch in CHANNELS:
                cs = channel_summary(preps, _channel_residuals(preps, spec, ch, model[ch]), ch, **wkw)
                negligible[ch] = cs['nrmse'] < settings.negligible_nrmse
            if all(negligible.values()):
                log('residuals of both channels are negligible: stop')
                break
            used = {c.name for ch in CHANNELS for c, _ in model[ch]} | set(rejected)
            scores = []
            for c in lib:
                if c.name in used or len(model[c.channel]) >= settings.max_effects or negligible[c.channel]:
                    continue                 # a 'white' channel is still scored (the gain threshold decides); a
                    # negligible one is not: a relative gain on a residual of nothing would be noise-fitting
                trial = model[c.channel] + [(c, np.asarray(c.x0, dtype=float))]
                try:
                    sse = _cv_sse(preps, spec, c.channel, trial, dec)
                except (FitError, ValueError, FloatingPointError) as exc:
                    log(f'  {c.name}: fit failed ({exc})')
                    continue
                gain = 1.0 - sse / cur_cv[c.channel] if cur_cv[c.channel] > 0 else 0.0
                n_eff = max(10.0, n_tot / max(1, settings.whiteness_decimation))
                pen = settings.bic_weight * math.log(n_eff) / n_eff
                per_param = gain / c.n_params - pen      # cross-validated gain per added parameter, penalised
                # ranking: the gain net of what its parameters cost (each must earn min_relative_gain + pen):
                # a supermodel (Stribeck over Coulomb) wins only by more than its extra parameters' cost, a
                # cheap partial explanation does not pre-empt the right effect with more parameters
                net = gain - c.n_params * (settings.min_relative_gain + pen)
                scores.append((net, per_param, c, sse, gain))
                log(f'  candidate {c.name:26s} ({c.channel:9s}) CV gain {gain:+.4f}, per parameter (penalised) '
                    f'{per_param:+.4f}, net {net:+.4f}')
            scores.sort(key=lambda s: -s[0])
            ranking_log.append([{'name': c.name, 'category': c.category, 'channel': c.channel,
                                 'cv_gain': float(g), 'n_params': c.n_params, 'net_gain': float(nt),
                                 'gain_per_parameter': float(s)} for nt, s, c, _, g in scores])
            accepted = None
            # accepted when its gain per added parameter (penalised) clears min_relative_gain (net >= 0)
            for nt, s, c, sse, g in scores:
                if nt < 0.0:
                    break
                eff, res = _refit(preps, spec, c.channel, model[c.channel] + [(c, np.asarray(c.x0, float))], dec)
                if hpreps:
                    hs = _sse(hpreps, spec, c.channel, eff)
                    if hs >= cur_hold[c.channel]:
                        log(f'  {c.name}: improves CV but not the held-out error: rejected')
                        rejected.append(c.name)
                        continue
                    cur_hold[c.channel] = hs
                alts = [{'name': c2.name, 'category': c2.category, 'cv_gain': float(g2)}
                        for _, _, c2, _, g2 in scores if c2 is not c and c2.channel == c.channel and abs(g2 - g) < 0.01]
                accepted = (c, eff, res, sse, alts)
                break
            if accepted is None:
                sw.lap('selection (equation error, both channels)')
                log('no candidate improves the held-out error enough: stop')
                break
            c, eff, res, sse, alts = accepted
            model[c.channel] = eff
            chan_fit[c.channel] = res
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
                     # candidates these data cannot tell from the chosen one (CV gain within 0.01): e.g. the
                     # LSP's and the crosshead's coordinate of a stretch where the lever j is nearly constant
                     'alternatives': alts,
                     '_rms': after}
            added.append(entry)
            log(f'added {c.name} ({c.category}, {c.channel}): ' +
                ', '.join(f'{k} = {v}' if isinstance(v, str) else
                          f'{k} = {v:.4g} +- ' + (f'{1.96 * entry["stderr"][k]:.2g}'
                                                  if entry['stderr'].get(k) is not None else 'undetermined')
                          for k, v in entry['parameters'].items())
                + f'; RMS {entry["rms_residual_n"]:.4g} N' +
                (f', held out {entry["rms_holdout_residual_n"]:.4g} N' if hsum else ''))
            sw.lap('selection (equation error, both channels)')
    except KeyboardInterrupt:
        interrupted = True
        log('interrupted: summarising what was finished')

    simplified = []
    for ch in CHANNELS:          # a supermodel or a look-alike pair the data do not need -> the simpler model
        if not interrupted and model[ch]:
            model[ch], done = _simplify(preps, spec, ch, model[ch], lib, dec, settings, n_tot, log)
            for d in done:
                simplified.append(d)
                into = next(c for c, _ in model[ch] if c.name == d['by'])
                first = next(i for i, a in enumerate(added) if a['name'] in d['replaced'])
                if all(a['name'] != d['by'] for a in added):   # the supermodel's entry becomes the simpler one's
                    a = added[first]
                    a.update(name=into.name, category=into.category, units=dict(zip(into.param_names, into.units)),
                             simplified_from=d['replaced'])
                added = [a for a in added if not (a['name'] in d['replaced'] and a['name'] != d['by'])]
    pruned = []
    for ch in CHANNELS:          # backward check: an effect the joint model no longer needs is dropped
        if not interrupted:
            model[ch], gone = _prune(preps, spec, ch, model[ch], dec, settings, n_tot, log)
            pruned.extend(gone)
    if pruned:
        added = [a for a in added if a['name'] not in pruned]
    for ch in CHANNELS:          # the joint refit of every accepted effect of the channel, at the end
        if model[ch] and not interrupted:
            eff, res = _refit(preps, spec, ch, model[ch], dec)
            model[ch] = eff
            chan_fit[ch] = res
            for (ce, _), th, se in zip(eff, res.thetas, res.stderr):
                fits[ce.name] = (th, se)
    sw.lap('joint refit (mechanics, thesis actuator)')
    final = {ch: channel_summary(preps, _channel_residuals(preps, spec, ch, model[ch]), ch, **wkw) for ch in CHANNELS}
    hfinal = ({ch: channel_summary(hpreps, _channel_residuals(hpreps, spec, ch, model[ch]), ch, **wkw)
               for ch in CHANNELS} if hpreps else None)
    floor = _quantisation_floor(fit_m, preps, spec, model, settings)
    for ch in CHANNELS:
        above = floor.get(ch) is not None and final[ch]['rms_n'] >= settings.unexplained_floor_ratio * floor[ch]
        if (not final[ch]['white'] or above) and final[ch]['nrmse'] >= settings.negligible_nrmse:
            where = _where(preps, _channel_residuals(preps, spec, ch, model[ch]))
            added.append({'name': f'unexplained_{ch}', 'category': 'unexplained', 'channel': ch,
                          'parameters': {'dominant_phase': where['phase'], 'phase_rms_n': where['phase_rms_n'],
                                         'dominant_position_m': where['position_m'],
                                         'position_rms_n': where['position_rms_n'],
                                         'dominant_time_s': where['time_s'], 'time_rms_n': where['time_rms_n'],
                                         'why': ('not white' if not final[ch]['white'] else '')
                                         + (' and ' if above and not final[ch]['white'] else '')
                                         + (f"{final[ch]['rms_n'] / floor[ch]:.2f} x the quantisation floor "
                                            f"({floor[ch]:.4g} N)" if above else '')},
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
                          'white_after': final[ch]['white'],
                          'quantisation_floor_n': floor.get(ch)} for ch in CHANNELS},
        'recordings': [m.recording_id for m in fit_m],
        'holdout_recordings': [m.recording_id for m in hold_m],
        'ranking': ranking_log,
        'rejected': rejected,
        'pruned': pruned,
        'simplified': simplified,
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
    sw.lap('summary and diagnostics')
    blocks = []
    for ch in CHANNELS:
        if model[ch] and ch in chan_fit:
            names = [(c.name, n, u) for c, _ in model[ch] for n, u in zip(c.param_names, c.units)]
            vals = np.concatenate([np.asarray(th, float) for _, th in model[ch]])
            blocks.append((ch, 'thesis' if ch == 'actuator' else None, names, vals, chan_fit[ch].cov))
    no_pressures = [p.recording_id for p in preps + hpreps if p.p_a_pa is None]
    if settings.hydraulic_channel and not interrupted and no_pressures:     # cannot identify it: said, not fitted
        summary['hydraulic_channel_not_fitted'] = (f'{", ".join(no_pressures)} record(s) no chamber pressures '
                                                   '(cylinder_force_n only): the hydraulic actuator channel cannot be '
                                                   'identified and is not fitted')
        log(summary['hydraulic_channel_not_fitted'])
    hydraulic_theta = None          # the jointly refitted hydraulic parameters (the report plots draw that model)
    if settings.hydraulic_channel and not interrupted and not no_pressures:
        hb = _hydraulic_stage(summary, effects_for_file, preps, hpreps, spec, log, sw, settings)
        if hb is not None:
            blocks.append(hb)
            hydraulic_theta = {key: float(value) for (_, key, _), value in zip(hb[2], hb[3])}
    summary['joint'] = joint_report(blocks)
    for pair in summary['joint']['trade_offs']:
        ja, jb = pair['joint_ci95'][pair['a']], pair['joint_ci95'][pair['b']]
        log(f"trade-off {pair['a']} vs {pair['b']}: correlation {pair['correlation']:+.2f}, joint 95 % "
            f"intervals [{ja[0]:.4g}, {ja[1]:.4g}] / [{jb[0]:.4g}, {jb[1]:.4g}]")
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
            headline = summary['channels']['actuator'].get('model', 'thesis')
            report.write_plots(report_dir, preps, hpreps, spec, model, log=log, actuator_headline=headline,
                               hydraulic_theta=hydraulic_theta if headline == 'hydraulic' else None)
        except Exception as exc:     # plots are a convenience; never lose the summary for them
            log(f'plots failed: {exc}')
        sw.lap('plots')
    if model_out is not None:
        from clamp_plant.model_file import save_fitted_model
        save_fitted_model(model_out, spec_path, effects_for_file, provenance)
        summary['model_file'] = str(model_out)
        log(f'fitted model written to {model_out}')
    summary['timing'] = sw.summary()
    if report_dir is not None:
        (Path(report_dir) / 'summary.json').write_text(json.dumps(summary, indent=2, default=_json_default))
        log(f'report written to {report_dir}')
    return json.loads(json.dumps(summary, default=_json_default))


def _hydraulic_stage(summary, effects_for_file, preps, hpreps, spec, log, sw=None,
                     settings: ValidationSettings | None = None):
    """Actuator channel with the plant's HydraulicActuator replayed on the measured motion and valve
    command (clamp_analysis.hydraulic_channel; recordings with chamber pressures only): its parameters are
    selected greedily, then refitted jointly (all accepted parameters together, bounded least squares), both
    on the criterion of `settings` (default: the chamber pressures p_A and p_B, output error in bar; the force
    F = p_A A_A - p_B A_B confounds the supply droop with the differential changeover, hydraulic_channel.CRITERIA).
    The actuator channel's `after` is the better of the two actuator models (force RMS, N, as before); the
    thesis-actuator figures stay under `actuator_thesis`. Every hydraulic effect is listed in `effects_added`
    (channel 'actuator', actuator_model 'hydraulic', its criterion). `hydraulic_pressures` holds the chamber
    pressure RMS per recording and over the held-out recordings, untuned vs fitted. Returns the joint block for
    `joint_report` (None when nothing was added)."""
    from . import hydraulic_channel
    from .candidates import covariance
    settings = settings or ValidationSettings()
    crit_s, crit_j = settings.hydraulic_search_criterion, settings.hydraulic_refit_criterion
    try:
        res = hydraulic_channel.search(preps, hpreps, spec, log=log, criterion=crit_s,
                                       drop_loss=settings.hydraulic_drop_loss)
        if sw is not None:
            sw.lap(f'hydraulic channel: greedy search ({crit_s})')
        block = None
        if res['theta']:
            theta, names, J, r, segs = hydraulic_channel.joint_fit(preps, spec, res['theta'], criterion=crit_j)
            cov, se = covariance(J, r, [np.subtract(*hydraulic_channel.bounds_of(k)[::-1]) for k in names],
                                 segments=segs if sum(segs) == r.size else None)
            res['theta_greedy'] = dict(res['theta'])
            res['theta'] = theta
            fit_f = hydraulic_channel.figures(preps, spec, theta)
            hold_f = hydraulic_channel.figures(hpreps, spec, theta) if hpreps else None
            res['final'] = {'fit_rms_n': fit_f['force_rms_n'], 'holdout_rms_n': hold_f['force_rms_n'] if hpreps else None,
                            'fit_pressure_rms_bar': fit_f['pressure_rms_bar'],
                            'holdout_pressure_rms_bar': hold_f['pressure_rms_bar'] if hpreps else None,
                            'fit_figures': fit_f, 'holdout_figures': hold_f}
            sed = dict(zip(names, se))
            for e in res['effects']:
                (key, _), = e['parameters'].items()
                x, sx = theta[key], float(sed[key])
                e['parameters_when_added'] = dict(e['parameters'])
                e['parameters'] = {key: x}
                e['stderr'] = {key: _fin(sx)}
                e['ci95'] = {key: [x - 1.96 * sx, x + 1.96 * sx] if math.isfinite(sx) else None}
                e['joint_refit_criterion'] = crit_j
            units = {k: u for _, _, k, u, _ in hydraulic_channel.HYDRAULIC_CANDIDATES}
            ename = {k: n for n, _, k, _, _ in hydraulic_channel.HYDRAULIC_CANDIDATES}
            block = ('actuator', 'hydraulic', [(ename[k], k, units[k]) for k in names],
                     np.array([theta[k] for k in names]), cov)
            if sw is not None:
                sw.lap(f'hydraulic channel: joint refit ({crit_j})')
            log(f'hydraulic joint refit ({crit_j}): '
                + ', '.join(f'{k} = {theta[k]:.4g} +- {1.96 * sed[k]:.2g}' for k in names)
                + f'; RMS {fit_f["force_rms_n"]:.4g} N, p_A/p_B {fit_f["pressure_rms_bar"]:.3g} bar'
                + (f'; held out {hold_f["force_rms_n"]:.4g} N, {hold_f["pressure_rms_bar"]:.3g} bar' if hpreps else ''))
    except KeyboardInterrupt:
        log('hydraulic channel interrupted; the thesis-actuator channel stands')
        summary['interrupted'] = True
        return None
    effects_for_file.extend(hydraulic_channel.model_file_entries(res))
    ch = summary['channels']
    ch['actuator_thesis'] = dict(ch['actuator'])
    hyd = {'unit': 'N', 'model': 'hydraulic', 'before': ch['actuator']['before'],
           'after': res['final']['fit_rms_n'], 'untuned_hydraulic': res['baseline']['fit_rms_n'],
           'criterion': {'search': crit_s, 'joint_refit': crit_j},
           'pressure_rms_bar': {'untuned_hydraulic': res['baseline']['fit_pressure_rms_bar'],
                                'after': res['final']['fit_pressure_rms_bar']}}
    if hpreps:
        hyd.update(holdout_before=ch['actuator'].get('holdout_before'), holdout_after=res['final']['holdout_rms_n'],
                   holdout_untuned_hydraulic=res['baseline']['holdout_rms_n'])
        hyd['pressure_rms_bar'].update(holdout_untuned_hydraulic=res['baseline']['holdout_pressure_rms_bar'],
                                       holdout_after=res['final']['holdout_pressure_rms_bar'])
    if hyd['after'] < ch['actuator']['after']:
        ch['actuator'] = hyd          # the headline actuator figure is the hydraulic model's
    base_rms = summary['final']['rms_force_residual_n']
    # explained fraction (the contract's, of the force residual, as before) and of the chamber pressures' residual
    # (what the channel fits by default), effect by effect as the greedy search added them
    frac = lambda b, a, r: float((b ** 2 - a ** 2) / r ** 2) if r and r > 0 else 0.0
    ref, ref_p = res['baseline']['fit_rms_n'], res['baseline']['fit_pressure_rms_bar']
    before, before_p = ref, ref_p
    for e in res['effects']:
        after, after_p = e['rms_residual_n'], e['rms_pressure_residual_bar']
        summary['effects_added'].append({**e, 'actuator_model': 'hydraulic', 'rms_force_residual_n': base_rms,
                                         'explained_fraction': frac(before, after, ref),
                                         'explained_fraction_pressures': frac(before_p, after_p, ref_p)})
        before, before_p = after, after_p
    summary['hydraulic_effects'] = res['effects']
    summary['hydraulic_untuned'] = res['baseline']
    cmp = hpreps or preps          # the replay compared on both chamber pressures, untuned vs fitted
    summary['hydraulic_pressures'] = {
        'recordings': [p.recording_id for p in cmp], 'held_out': bool(hpreps),
        'criterion': {'search': crit_s, 'joint_refit': crit_j},
        'untuned': hydraulic_channel.pressure_errors(cmp, spec, {}),
        'fitted': hydraulic_channel.pressure_errors(cmp, spec, res['theta']),
        # over all compared recordings' fit masks, [bar]: p_A, p_B and sqrt(mean of the two mean squares)
        'rms_bar': {'untuned': res['baseline']['holdout_figures' if hpreps else 'fit_figures'],
                    'fitted': res['final']['holdout_figures' if hpreps else 'fit_figures']}}
    log(f'actuator (hydraulic) RMS {res["baseline"]["fit_rms_n"]:.4g} -> {res["final"]["fit_rms_n"]:.4g} N'
        + (f'; held out {res["baseline"]["holdout_rms_n"]:.4g} -> {res["final"]["holdout_rms_n"]:.4g} N' if hpreps else ''))
    rb = summary['hydraulic_pressures']['rms_bar']
    log(f'hydraulic chamber pressures{" (held out)" if hpreps else ""}: p_A {rb["untuned"]["p_a_rms_bar"]:.3g} -> '
        f'{rb["fitted"]["p_a_rms_bar"]:.3g} bar, p_B {rb["untuned"]["p_b_rms_bar"]:.3g} -> '
        f'{rb["fitted"]["p_b_rms_bar"]:.3g} bar RMS')
    return block


CHI2_2DOF_95 = 5.991            # chi^2 quantile, 2 degrees of freedom, 95 %
TRADE_OFF_CORRELATION = 0.8


def joint_report(blocks) -> dict:
    """The parameters of every accepted effect of both channels with their joint covariance and correlation
    matrix. `blocks`: (channel, actuator_model, [(effect, parameter, unit)], values, cov) per jointly fitted
    set; the equation-error channels share no parameter (each residual is a function of its own channel's
    parameters only), so the covariance is block-diagonal across blocks by construction. Pairs with
    |correlation| > 0.8 are named with their joint 95 % intervals: the projections of the 95 % confidence
    ellipse of the pair (theta_i +- sqrt(chi2_2(0.95)) se_i), wider than the single-parameter ones."""
    labels, vals, units, chans = [], [], [], []
    covs = []
    for ch, am, names, v, cov in blocks:
        for (e, n, u) in names:
            labels.append(f'{e}.{n}')
            units.append(u)
            chans.append(ch if am is None else f'{ch}:{am}')
        vals.extend(float(x) for x in v)
        covs.append(np.asarray(cov, dtype=float) if cov is not None else np.full((len(names), len(names)), np.nan))
    k = len(labels)
    C = np.zeros((k, k))
    i = 0
    for c in covs:
        m = c.shape[0]
        C[i:i + m, i:i + m] = c
        i += m
    se = np.sqrt(np.abs(np.diag(C))) if k else np.zeros(0)
    with np.errstate(invalid='ignore', divide='ignore'):
        R = C / np.outer(se, se) if k else np.zeros((0, 0))
    pairs = []
    z2 = math.sqrt(CHI2_2DOF_95)
    for a in range(k):
        for b in range(a + 1, k):
            r = R[a, b]
            if math.isfinite(r) and abs(r) > TRADE_OFF_CORRELATION:
                iv = lambda i, z: [float(vals[i] - z * se[i]), float(vals[i] + z * se[i])]
                pairs.append({'a': labels[a], 'b': labels[b], 'correlation': float(r),
                              'joint_ci95': {labels[a]: iv(a, z2), labels[b]: iv(b, z2)},
                              'ci95_alone': {labels[a]: iv(a, 1.96), labels[b]: iv(b, 1.96)}})
    fin = lambda x: float(x) if math.isfinite(float(x)) else None
    return {'parameters': labels, 'channels': chans, 'units': units, 'values': vals,
            'stderr': [fin(x) for x in se], 'covariance': [[fin(x) for x in row] for row in C],
            'correlation': [[fin(x) for x in row] for row in R], 'trade_offs': pairs,
            'note': 'block-diagonal across channels: the equation-error residual of a channel depends on its '
                    'own parameters only'}


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f'not JSON serialisable: {type(o).__name__}')
