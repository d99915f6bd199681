"""The report of benchmarks/standin_deploy.py (issue 13 must-show 5): report.md, report.json and the plot
velocity vs position twin vs stand-in, written from the stage files that exist (complete: false when some
stage is missing or the run was interrupted)."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

import standin_plant as sp

FIRST_CUT_MIN = 0.05
EFFECTS_NOTE = ("a laminar seal leak A <-> B (when the stand-in was made outside the library; since then the plant's "
                "piston leakage, candidate piston_leakage, has the same law: a recall check) and a spool hysteresis "
                "(play 3 % of the full opening, spring-centred: full from |u| >= 1 V, 0 at 0 V; outside the candidate "
                "library: no candidate has memory in the command path)")


def _f(x, fmt='.4f'):
    return '-' if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _mm(m: dict | None) -> str:
    if not m:
        return '-'
    return ' / '.join(_f(1e3 * v, '.1f') if v is not None else '-' for v in m.values())


def _truth_and_fit(machine_model: str | None, fitted: list | None, deviations: dict | None = None) -> list[dict]:
    """Hydraulic and mechanical quantities: the stand-in's truth against what the fit found (the wrapper's own
    effects from the ``deviations``: the leak against the fitted piston leakage, the play against what a
    memoryless command-path candidate could take of it)."""
    rows = []
    if not machine_model or not fitted:
        return rows
    truth_doc = json.loads(Path(machine_model).read_text())
    dev = [e for e in truth_doc['effects'] if e['name'] == 'standin_deviation'][0]
    fit_h, fit_s = {}, {}
    for e in fitted:
        fit_h.update(e.get('hydraulic_parameters') or {})
        fit_s.update(e.get('spec_changes') or {})
    for k, v in dev['hydraulic_parameters'].items():
        rows.append({'quantity': k, 'stand-in': v, 'fitted': fit_h.get(k)})
    for k in ('hydraulics.valve_flow_scale', 'hydraulics.pump_max_flow_m3s'):
        rows.append({'quantity': k, 'stand-in': dev['spec_changes'].get(k), 'fitted': fit_s.get(k)})
    if dev_wrapper := (deviations or {}):
        rows.append({'quantity': 'seal leak C_L / leakage_conductance_m3_per_s_pa [m^3/(s Pa)]',
                     'stand-in': dev_wrapper.get('leak_m3_per_s_pa'),
                     'fitted': fit_h.get('leakage_conductance_m3_per_s_pa')})
        play_v = 10.0 * dev_wrapper.get('spool_play', 0.0)
        rows.append({'quantity': 'spool play [V] (no candidate; deadband_v of spool_overlap is the nearest, memoryless)',
                     'stand-in': play_v, 'fitted': next((e['parameters'].get('deadband_v') for e in fitted
                                                         if 'deadband_v' in (e.get('parameters') or {})), None)})
        rows.append({'quantity': 'extra command delay [s] (command_delay: what a lagging spool could look like)',
                     'stand-in': 0.0, 'fitted': next((e['parameters'].get('extra_delay_s') for e in fitted
                                                      if 'extra_delay_s' in (e.get('parameters') or {})), None)})
    return rows


def write_report(out: Path, res: dict, molds, conditions, meta: dict, complete: bool) -> bool:
    rec = (res.get('record') or {}).get('recordings', {})
    val = res.get('validate') or {}
    twin_stock = {}
    for key, stage in res.items():
        if key.startswith('twin_stock_') and stage:
            twin_stock.update(stage.get('rows', {}))
    rows, all_ok, missing = [], True, []
    for mold in molds:
        tag = f'{mold / 1000:.0f}t'
        stock = next((r for r in rec.values() if r['mold_mass_kg'] == mold and r['clamp_percent'] == 100.0), None)
        tuned, dep, ts = res.get(f'tune_{tag}'), res.get(f'deploy_{tag}'), twin_stock.get(f'{mold:.0f}')
        if stock is None or tuned is None or dep is None or ts is None:
            missing.append(tag)
            all_ok = False
            rows.append({'mold_t': mold / 1000, 'missing': True,
                         'tune_exit': None if tuned is None else tuned['run']['exit'],
                         'tune_last_line': None if tuned is None else tuned['run']['last_line']})
            continue
        prov = tuned.get('provenance') or {}
        own = res.get(f'stock_standin_{tag}')          # the stock cycle with the stand-in's own contact position
        stock_s = own['duration_s'] if own else stock['stock_duration_s']
        twin_tuned = prov.get('nominal_duration_s', math.nan)
        pred_cut = (ts['duration_s'] - twin_tuned) / ts['duration_s']
        online = dep['online']
        first = online[0] if online else None
        first_s = first['duration_s'] if first else math.nan
        deliv_cut = (stock_s - first_s) / stock_s
        cyc_ok = [c['ok'] for c in online] + [dep['first_run']['ok']]
        r = {'mold_t': mold / 1000, 'stock_standin_s': stock_s, 'stock_recording_s': stock['stock_duration_s'],
             'stock_own_contact': own is not None,
             'stock_standin_violations': len(own['violations']) if own else len(stock['stock_violations']),
             'twin_stock_s': ts['duration_s'], 'twin_tuned_s': twin_tuned, 'predicted_cut': pred_cut,
             'first_cycle_s': first_s, 'delivered_cut': deliv_cut, 'gap_pp': 100 * (pred_cut - deliv_cut),
             'first_faster_5pct': bool(deliv_cut >= FIRST_CUT_MIN), 'online_cycles': len(online),
             'online_durations_s': [c['duration_s'] for c in online],
             'all_cycles_ok': bool(all(cyc_ok)), 'cycle_checks': [c['checks'] for c in online],
             'violations_online': sum(len(c['violations']) for c in online),
             'violations_first_run': len(dep['first_run']['violations']),
             'v_mp_max': max(c['v_mp_max_mps'] for c in online + [dep['first_run']]),
             'v_dk_max': max(c['v_dk_max_mps'] for c in online + [dep['first_run']]),
             'lock_mm': [c['lock_mm'] for c in online + [dep['first_run']]],
             'force_ratio': [c['force_ratio'] for c in online + [dep['first_run']]],
             'peak_ratio': [c['peak_ratio'] for c in online + [dep['first_run']]],
             'points_deployed': dep['loaded']['reference_points_m'],
             'points_online': [c['decel_points_m'] for c in online],
             'margins_online_mm': [{k: 1e3 * v for k, v in c['margins_m'].items()} for c in online],
             'tune_converged': (tuned.get('tuning') or {}).get('converged'),
             'tune_violations': prov.get('violations_while_tuning'),
             'margins_reached_mm': {k: 1e3 * v for k, v in (prov.get('margins_reached_m') or {}).items()},
             'params_file': tuned.get('params_file'), 'tune_wall_s': tuned['run']['wall_s']}
        all_ok &= r['all_cycles_ok'] and r['first_faster_5pct']
        rows.append(r)
    meta.setdefault('written_utc', time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()))
    report = {'complete': complete and not missing, 'meta': meta, 'rows': rows, 'missing': missing,
              'all_criteria_met': bool(all_ok and not missing), 'deviations': sp.NOMINAL.__dict__,
              'directions': (res.get('directions') or {}).get('rows'),
              'recordings': {k: {kk: vv for kk, vv in v.items() if kk != 'trace'} for k, v in rec.items()},
              'validate': val, 'validate_no_play': res.get('validate_no_play'),
              'recordings_no_play': {k: {kk: vv for kk, vv in v.items() if kk != 'trace'}
                                     for k, v in ((res.get('record_no_play') or {}).get('recordings') or {}).items()},
              'truth_vs_fit': _truth_and_fit((res.get('record') or {}).get('machine_model_file'), val.get('effects'),
                                             (res.get('record') or {}).get('deviations')),
              'truth_vs_fit_no_play': _truth_and_fit((res.get('record_no_play') or {}).get('machine_model_file'),
                                                     (res.get('validate_no_play') or {}).get('effects'),
                                                     (res.get('record_no_play') or {}).get('deviations')),
              'phase_times': _phase_rows(res, molds),
              'stage_walls_s': {k: v.get('stage_wall_s') for k, v in res.items() if isinstance(v, dict)}}
    from clamp_harness.outputs import write_json
    write_json(out / 'report.json', report, report['complete'], force=True, what='report')
    _markdown(out, report)
    _plot(out, res, molds)
    return report['all_criteria_met']


def _phase_rows(res: dict, molds) -> dict:
    """Per mold: seconds per phase of the stand-in's stock cycle, the twin's stock and tuned cycles and the first
    deployed cycle on the stand-in (where a slower or faster cycle spends its time)."""
    out = {}
    for mold in molds:
        tag = f'{mold / 1000:.0f}t'
        cols = {'stand-in stock': res.get(f'stock_standin_{tag}'),
                'twin stock': ((res.get(f'twin_stock_{tag}') or {}).get('rows') or {}).get(f'{mold:.0f}'),
                'twin tuned': res.get(f'twin_trace_{tag}'),
                'stand-in tuned (1st)': (res.get(f'deploy_{tag}') or {}).get('first_run')}
        table = {}
        for name, c in cols.items():
            if not c or 'phases_s' not in c:
                continue
            split = c.get('closing_split_s') or {}
            table[name] = {'closing: to MP zone': split.get('to_mold_protection'),
                           'closing: MP zone': split.get('mold_protection_zone'),
                           'closing: DK zone to contact': split.get('die_kiss_zone'),
                           **{ph: c['phases_s'].get(ph) for ph in ('clamping', 'hold', 'easing', 'opening')},
                           'cycle (duration_s)': c.get('duration_s')}
        if table:
            out[tag] = table
    return out


def _markdown(out: Path, rep: dict) -> None:
    m = rep['meta']
    la, lb = m['load_before'], m['load_after']
    md = ['# Must-show 5: deploy on a machine that is not the twin (stand-in)', '',
          f'`{m["command"]}`' + ('' if rep['complete'] else '  **INCOMPLETE** (missing: '
                                  + ', '.join(rep['missing'] or ['interrupted']) + ')'), '',
          (f'Report and plot redrawn from the stage files by `{m["regenerated_by"]}` at {m["regenerated_at_utc"]} UTC '
           '(no stage run); the run that made them: ' if m.get('regenerated_by') else '')
          + f'Written {m.get("written_utc") or time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}; '
          f'{"that" if m.get("regenerated_by") else "this"} invocation '
          f'{m["wall_s"]:.0f} s wall on the '
          f'shared 2-core host, load average before {la[0]:.1f} / {la[1]:.1f} / {la[2]:.1f}, after '
          f'{lb[0]:.1f} / {lb[1]:.1f} / {lb[2]:.1f} (stages reused from earlier invocations keep their own wall times '
          'in stages/*.json). ' + (f'**STALE stages used (their inputs changed since they ran): {", ".join(m["stale_stages"])}.** ' if m.get('stale_stages') else '') + ('QUICK run (one mold). ' if m['quick'] else '')
          + f'`clamp tune cycle --cycles {m["tune_cycles"]}`, {m["online_cycles"]} online C2C cycles per mold.', '',
          '## The stand-in (tests/standin/standin_plant.py)', '',
          'The split-A twin (reports/validation/split_A/fitted_model.json) with these deviations, set before any fit, '
          'plus ' + EFFECTS_NOTE + ' and 0.15 bar pressure-sensor noise; attached '
          'through the plant interface only (the project plant is composed, not edited).', '',
          '| quantity | factor | Monte-Carlo band |', '|---|---|---|']
    md += [f'| {r["quantity"]} | {r["factor"]:g} | {r["band"]} |' for r in sp.NOMINAL.table()]
    for key in ('validate', 'validate_no_play'):        # the actuator model of each entry, from the fit's summary
        v = rep.get(key)
        if v:
            try:
                full = json.loads((Path(v['fitted_model']).parent / 'summary.json').read_text())['effects_added']
                model_of = {e['name']: e.get('actuator_model') for e in full}
                for e in v['effects_added']:
                    e.setdefault('actuator_model', model_of.get(e['name']))
            except (OSError, ValueError, KeyError):
                pass
    if rep['directions']:
        md += ['', '### Do the deviations erode the margin? (stage directions: closing, 10 t, flow-valve controller '
               'with the hydraulic profile, controller on the split-A model; each deviation alone and its opposite)', '',
               '| case | mold-protection margin mm | die-kiss margin mm | v max in MP zone | v max in DK zone | '
               'violations | closing s | lock mm |', '|---|---|---|---|---|---|---|---|']
        for name, r in rep['directions'].items():
            lock = r.get('lock_position_m')
            md.append(f'| {name} | {_f(1e3 * r["margins_m"]["mold_protection"], ".1f")} | '
                      f'{_f(1e3 * r["margins_m"]["die_kiss"], ".1f")} | {_f(r["v_mp_max_mps"], ".3f")} | '
                      f'{_f(r["v_dk_max_mps"], ".3f")} | {r["violations"]} | {_f(r["duration_s"])} | '
                      f'{"-" if lock is None else _f(1e3 * lock, ".2f")} |')
    md += ['', '## Recordings (sidecar stock controller, M01\'s gains and profile, on the stand-in) = the stand-in\'s '
           'stock cycles', '', '| id | mold t | clamp % | rows | stock cycle s | stock closing s | violations | '
           'margins MP / DK / opening mm | leak A->B l |', '|---|---|---|---|---|---|---|---|---|']
    for rid, r in rep['recordings'].items():
        md.append(f'| {rid} | {r["mold_mass_kg"] / 1000:g} | {r["clamp_percent"]:g} | {r["rows"]} | '
                  f'{_f(r["stock_duration_s"])} | {_f(r["stock_closing_s"])} | {len(r["stock_violations"])} | '
                  f'{_mm(r["stock_margins_m"])} | {_f(r["leak_volume_l"], ".2f")} |')
    v = rep['validate']
    if v:
        md += ['', '## The fit (`' + v['run']['command'] + '`)', '',
               f'exit {v["run"]["exit"]}, {v["run"]["wall_s"]:.0f} s; last line: `{v["run"]["last_line"]}`', '',
               'Effects added (summary.json `effects_added`; model: the actuator model of the channel, thesis = the '
               'force-gain equation-error channel, hydraulic = the HydraulicActuator replay):', '',
               '| name | channel | model | category | parameters |', '|---|---|---|---|---|']
        for e in v['effects_added']:
            par = ', '.join(f'{k} {x:.4g}' if isinstance(x, (int, float)) else f'{k} {x}'
                            for k, x in (e.get('parameters') or {}).items())
            md.append(f'| {e["name"]} | {e.get("channel")} | {e.get("actuator_model") or "-"} | {e.get("category")} '
                      f'| {par} |')
        if rep['truth_vs_fit']:
            md += ['', 'Hydraulic quantities, stand-in truth vs fitted (not found: the twin keeps the spec / '
                   'HydraulicParams default, spool 0.010 s, pump 0.015 m^3/s):', '', '| quantity | stand-in | fitted |',
                   '|---|---|---|']
            md += [f'| {r["quantity"]} | {_f(r["stand-in"], ".4g")} | '
                   f'{"not found" if r["fitted"] is None else _f(r["fitted"], ".4g")} |' for r in rep['truth_vs_fit']]
    v0 = rep.get('validate_no_play')
    if v and v0:
        md += ['', '### What the spool hysteresis does to the fit (the same stand-in without the play, recorded and '
               'fitted the same way: `' + v0['run']['command'] + '`)', '',
               '| effect | parameter | fitted with the play | fitted without the play |', '|---|---|---|---|']
        with_play = {e['name']: e.get('parameters') or {} for e in v['effects_added']}
        without = {e['name']: e.get('parameters') or {} for e in v0['effects_added']}
        for name in list(with_play) + [n for n in without if n not in with_play]:
            a, b = with_play.get(name, {}), without.get(name, {})
            for k in list(a) + [k for k in b if k not in a]:
                fa, fb = a.get(k), b.get(k)
                if isinstance(fa, (list, str)) or isinstance(fb, (list, str)):
                    continue
                md.append(f'| {name} | {k} | {_f(fa, ".4g") if name in with_play else "not found"} | '
                          f'{_f(fb, ".4g") if name in without else "not found"} |')
        if rep.get('truth_vs_fit_no_play'):
            md += ['', 'Without the play, truth vs fitted: ' + '; '.join(
                f'{r["quantity"].split(" (")[0]} {_f(r["stand-in"], ".4g")} vs '
                f'{"not found" if r["fitted"] is None else _f(r["fitted"], ".4g")}'
                for r in rep['truth_vs_fit_no_play']) + '.']
        for label, vv in (('with the play', v), ('without the play', v0)):
            trials = [x for x in (vv['run'].get('hydraulic_search_log') or []) if 'piston_leakage' in x]
            if 'hydraulic_search_log' not in vv['run']:
                md += ['', f'The leak (recall), {label}: this validate stage ran before the benchmark kept the '
                       'hydraulic search log; its stderr (every piston_leakage trial) is in the log of the invocation '
                       'that ran it (reports/standin/logs/*.stderr.txt, the stage ran at '
                       f'{vv.get("ran_at_utc", "?")} UTC).']
            if trials:
                md += ['', f'The leak (recall), {label}: the hydraulic search\'s piston_leakage trials, one per round '
                       '(`clamp validate` stderr): ' + '; '.join('`' + t.split('piston_leakage', 1)[1].strip() + '`'
                                                                  for t in trials) + '.']
        moved = []
        for name in with_play:
            for k, fa in with_play[name].items():
                fb = without.get(name, {}).get(k)
                if isinstance(fa, (int, float)) and isinstance(fb, (int, float)) and fa > 0 and fb > 0:
                    moved.append((abs(math.log(fa / fb)), name, k, fa, fb))
        moved.sort(reverse=True)
        only_with = [n for n in with_play if n not in without]
        only_without = [n for n in without if n not in with_play]
        unexplained = [e for e in v['effects_added'] if e.get('category') == 'unexplained']
        md += ['', 'Read from the two fits: effects only with the play: ' + (', '.join(only_with) or 'none')
               + '; only without it: ' + (', '.join(only_without) or 'none') + '; the parameters that moved most '
               '(with / without): ' + '; '.join(f'{n}.{k} {fa:.4g} / {fb:.4g} ({100 * (fa / fb - 1):+.0f} %)'
                                                  for _, n, k, fa, fb in moved[:5]) + '. Named unexplained: '
               + (', '.join(f'{e["name"]} (channel {e.get("channel")}, model {e.get("actuator_model") or "-"}, '
                            f'dominant phase {(e.get("parameters") or {}).get("dominant_phase")})' for e in unexplained)
                  or 'nothing')
               + ' (validate names unexplained residual for the equation-error channels only; the hydraulic replay '
               'has no unexplained entry).']
        ho, ho0 = v.get('holdout') or {}, v0.get('holdout') or {}
        hp = ((v.get('hydraulic_pressures') or {}).get('fitted') or {})
        hp0 = ((v0.get('hydraulic_pressures') or {}).get('fitted') or {})
        md += ['', f'Held-out force residual (S02): with the play {_f(ho.get("rms_force_residual_after_n"), ".0f")} N, '
               f'without {_f(ho0.get("rms_force_residual_after_n"), ".0f")} N. Held-out chamber pressures, fitted twin '
               'replayed on S02 (RMS p_A / p_B): with the play '
               + ', '.join(f'{_f(x["p_a_rms_pa"] / 1e5, ".2f")} / {_f(x["p_b_rms_pa"] / 1e5, ".2f")} bar' for x in hp.values())
               + ', without ' + ', '.join(f'{_f(x["p_a_rms_pa"] / 1e5, ".2f")} / {_f(x["p_b_rms_pa"] / 1e5, ".2f")} bar'
                                          for x in hp0.values()) + '.']
    md += ['', '## Deploy: the written params file on the stand-in, online C2C running', '',
           '| mold t | stand-in stock s (recording run) | stock violations | twin stock s | twin tuned s | cut predicted | '
           'stand-in 1st cycle s | cut delivered | gap pp | >= 5 % | cycles | violations | v max MP / DK m/s | lock mm '
           '| F / F_set | peak | all ok |', '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rep['rows']:
        if r.get('missing'):
            md.append(f'| {r["mold_t"]:g} | missing (tune exit {r["tune_exit"]}: {r["tune_last_line"]}) |'
                      + ' |' * 15)
            continue
        md.append(f'| {r["mold_t"]:g} | {_f(r["stock_standin_s"])} ({_f(r["stock_recording_s"])}) | '
                  f'{r["stock_standin_violations"]} | {_f(r["twin_stock_s"])} | '
                  f'{_f(r["twin_tuned_s"])} | {100 * r["predicted_cut"]:.2f} % | {_f(r["first_cycle_s"])} | '
                  f'{100 * r["delivered_cut"]:.2f} % | {r["gap_pp"]:+.2f} | {"yes" if r["first_faster_5pct"] else "NO"} '
                  f'| {r["online_cycles"]} + 1 | {r["violations_online"] + r["violations_first_run"]} | '
                  f'{r["v_mp_max"]:.3f} / {r["v_dk_max"]:.3f} | '
                  f'{min(r["lock_mm"]):.3f}-{max(r["lock_mm"]):.3f} | '
                  f'{min(r["force_ratio"]):.4f}-{max(r["force_ratio"]):.4f} | {max(r["peak_ratio"]):.4f} | '
                  f'{"yes" if r["all_cycles_ok"] else "NO"} |')
    md += ['', 'Cut = (stock - tuned) / stock of the cycle duration (run summary `duration_s`: closing command to '
           'the end of the opening). Predicted: on the fitted twin, its stock cycle (the sidecar stock controller and '
           'profile) against the tuned file\'s nominal run (provenance `nominal_duration_s`). Delivered: on the '
           'stand-in, its stock cycle (stage stock_standin: the sidecar stock controller and profile with the reference\'s '
           'contact position at the stand-in\'s own; in brackets the recording run, whose reference had the nominal '
           'spec\'s contact, ~10 mm early) against the first online C2C cycle at the deployed points. '
           'Cycles = online C2C cycles + the first deployed run recorded for the figure; every one judged: no limit '
           'violation of any kind, zone maxima of the TRUE speed <= 0.68 / 0.24 m/s, lock 0.75-1.25 mm, settled '
           'clamp force within 2 %, peak <= 102 %.', '']
    for r in rep['rows']:
        if r.get('missing'):
            continue
        md.append(f'* {r["mold_t"]:g} t: tuned file margins reached {", ".join(f"{k} {x:.1f}" for k, x in r["margins_reached_mm"].items())} mm '
                  f'(converged {r["tune_converged"]}, violations while tuning {r["tune_violations"]}); points deployed '
                  f'{ {k: round(x, 4) for k, x in r["points_deployed"].items()} }; online cycle durations '
                  f'{", ".join(f"{d:.4f}" for d in r["online_durations_s"])} s, measured margins '
                  + '; '.join(', '.join(f'{k} {x:.1f}' for k, x in mm.items()) for mm in r['margins_online_mm']) + ' mm.')
    if rep.get('phase_times'):
        md += ['', '## Where the cycle time goes (seconds per phase; closing split at the zone starts)', '',
               'Phases of the reference (phase_code), counted in 1 ms ticks; the duration (closing command to the open '
               'end) also holds the part of the opening after the open end tolerance, so the phases sum close to, not '
               'exactly to, it. Stand-in stock: stage stock_standin; twin stock / tuned: stages twin_stock / twin_trace; '
               'stand-in tuned: the first deployed run.', '']
        for tag, table in rep['phase_times'].items():
            names = list(table)
            keys = list(next(iter(table.values())))
            md += [f'**{tag}**', '', '| phase | ' + ' | '.join(names) + ' | tuned - stock on the stand-in |',
                   '|---|' + '---|' * (len(names) + 1)]
            for k in keys:
                vals = [table[n].get(k) for n in names]
                a, b = table.get('stand-in stock', {}).get(k), table.get('stand-in tuned (1st)', {}).get(k)
                d = '-' if a is None or b is None else f'{b - a:+.3f}'
                md.append(f'| {k} | ' + ' | '.join(_f(x, '.3f') for x in vals) + f' | {d} |')
            md.append('')
    walls = rep.get('stage_walls_s') or {}
    md += ['', f'All criteria met: {"yes" if rep["all_criteria_met"] else "NO"}.', '',
           '![velocity vs position](velocity_vs_position.png)', '',
           'Grey: the stand-in\'s stock cycle (the recording run); blue: the tuned file on the fitted twin; orange '
           'dashed: the same file on the stand-in (the first deployed run); red: the zone limits over their zones (mold '
           'protection to the die-kiss start, die kiss to the contact); dotted: the stand-in\'s contact, after it the '
           'clamping stroke (no zone limit).', '',
           '## Notes and limits', '',
           '* The recordings ran with the reference\'s contact position of the nominal spec (0.1846 m at 100 %); the '
           'stand-in\'s mold touches ~10 mm later. The stock baseline of the cut is therefore the stage stock_standin '
           '(the same controller and profile with the stand-in\'s own contact position); the fit was made on the '
           'recordings as they are.',
           f'* C2C: `clamp tune cycle --cycles {m["tune_cycles"]}` per mold on the fitted twin; online, '
           f'{m["online_cycles"]} cycles per mold on the stand-in (band corners and step checks on the twin).',
           '* Stage wall times (s, each run once; reused stages keep theirs, with their load average in stages/*.json): '
           + ', '.join(f'{k} {v:.0f}' for k, v in walls.items() if isinstance(v, (int, float))) + '.',
           '* The small version of the chain is the test tests/standin/test_standin_deploy.py (closing recordings at '
           '0 t / 100 % and 10 t / 60 %, `clamp validate`, `clamp tune closing --margins thesis --cycles 3`, the '
           'written file on the stand-in) and its check that the spool play acts.', '']
    (out / 'report.md').write_text('\n'.join(md) + '\n')


def _plot(out: Path, res: dict, molds) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    n = max(1, len(molds))
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.0), squeeze=False)
    rec = (res.get('record') or {}).get('recordings', {})
    for ax, mold in zip(axes[0], molds):
        tag = f'{mold / 1000:.0f}t'
        tw, dep = res.get(f'twin_trace_{tag}'), res.get(f'deploy_{tag}')
        stock = next((r for r in rec.values() if r['mold_mass_kg'] == mold and r['clamp_percent'] == 100.0), None)
        if stock:
            ax.plot(stock['trace']['q_m'], np.abs(stock['trace']['v_mps']), color='0.6', lw=0.8,
                    label='stand-in, stock')
        if tw:
            ax.plot(tw['q_m'], np.abs(tw['v_mps']), lw=1.0, label='twin, tuned file')
        if dep:
            ax.plot(dep['trace_first']['q_m'], np.abs(dep['trace_first']['v_mps']), lw=1.0, ls='--',
                    label='stand-in, tuned file')
        # the zones apply to the closing movement up to the contact (clamp_harness.summary): mold protection from
        # its start to the die-kiss start, die kiss from there to the contact (after it: the clamping stroke)
        from clamp_plant.spec import MachineSpec
        prof = MachineSpec.load().profile
        x_mp, x_dk = prof.mold_protection_start_m, prof.die_kiss_position_m
        contact = (res.get(f'stock_standin_{tag}') or {}).get('q_contact_m', 0.0)
        ax.plot([x_mp, x_dk], [prof.mold_protection_speed_mps] * 2, color='r', lw=1.2, label='zone limits')
        ax.plot([x_dk, contact], [prof.die_kiss_speed_mps] * 2, color='r', lw=1.2)
        if contact:
            ax.axvline(contact, color='0.3', lw=0.6, ls=':', label='contact (stand-in)')
        ax.set_xlim(1.0, 0.0)
        ax.set_ylim(0.0, 1.3)
        ax.set_xlabel('crosshead position q [m]')
        ax.set_ylabel('|true speed| [m/s]')
        ax.set_title(f'closing, {mold / 1000:g} t')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / 'velocity_vs_position.png', dpi=110)
    plt.close(fig)
