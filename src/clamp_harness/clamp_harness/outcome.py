"""The outcome of a `clamp` command: its exit code, its ONE last line, and the terminal view of its result.

Every command ends (without --json) with one line on stdout (cli-contract "Additions"):
  ``ok <key figures>`` | ``FAILED: <reason>`` | ``STOPPED: <safety stop> <where>``.
The full structure goes to --json (with the same line under ``outcome``) or to --result FILE.json. In the
terminal view, lists longer than `LIST_HEAD` entries are summarised (count, first, last), and a comparison
lists only the signals that differ.

Exit codes (one meaning for every command): 0 ok; 1 the run failed, was stopped by the safety chain, or was
interrupted (SIGINT/SIGTERM: what was finished is written with ``complete: false``); 2 bad input.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
LIST_HEAD = 5           # a list with more entries is summarised in the terminal
SIGNALS_SHOWN = 10      # a comparison shows at most this many differing signals
COUNTS_SHOWN = 10       # a table of counters with more entries shows its nonzero ones (or their total)


def failure_reason(result: Mapping[str, Any]) -> str | None:
    """Why the command failed (None: it did not). Interruption first: a stopped run is not a finished one."""
    if result.get('interrupted'):
        return 'interrupted (SIGINT/SIGTERM); what was finished is written with complete: false'
    if result.get('failure'):
        return str(result['failure'])
    violations = result.get('limit_violations') or []
    if violations:
        first = violations[0]
        kind = first.get('kind', 'limit') if isinstance(first, Mapping) else str(first)
        return f'{len(violations)} limit violation(s), first {kind}' + _at(first)
    if isinstance(result.get('violations'), int) and result['violations'] > 0:
        return f'{result["violations"]} limit violation(s) while tuning'
    if result.get('failed'):
        return str(result.get('stopped_by') or 'the run failed')
    return None


def _at(entry: Any) -> str:
    if not isinstance(entry, Mapping):
        return ''
    parts = []
    for key, fmt in (('position_m', ' at q = {:.4f} m'), ('t_s', ' t = {:.3f} s'), ('tick', ' tick {}'),
                     ('peak_mps', ', peak {:.4f} m/s'), ('limit_mps', ' > limit {:.4f} m/s')):
        value = entry.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            parts.append(fmt.format(value))
    return ''.join(parts)


def _fig(result: Mapping[str, Any], key: str, fmt: str) -> str | None:
    value = result.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return f'{key} {value:{fmt}}'


def key_figures(command: str, result: Mapping[str, Any]) -> str:
    """The few numbers of a command an engineer reads first."""
    figs: list[str | None] = []
    if command in ('simulate', 'launch'):
        figs = [_fig(result, 'duration_s', '.4f'), _fig(result, 'speed_at_mold_protection_mps', '.4f'),
                _fig(result, 'speed_at_die_kiss_mps', '.4f'), _fig(result, 'peak_clamp_force_n', '.4g')]
        timing = result.get('timing') or {}     # late ticks mean something on the wall clock only
        if result.get('mode') == 'realtime' and isinstance(timing, Mapping) and timing.get('late_ticks') is not None:
            figs.append(f'late_ticks {timing["late_ticks"]}/{timing.get("ticks")}')
    elif command == 'tune':
        figs = [_fig(result, 'baseline_duration_s', '.4f'), _fig(result, 'final_duration_s', '.4f'),
                _fig(result, 'reduction_percent', '.2f'), f'cycles {len(result.get("cycles") or [])}']
    elif command == 'compare':
        signals = result.get('signals') or {}
        differing = [k for k, v in signals.items() if not _zero(v)]
        figs = [f'identical {bool(result.get("identical"))}', f'signals {len(signals)}',
                f'differing {len(differing)}', f'missing_samples {sum((result.get("missing_samples") or {}).values())}']
    elif command == 'validate':
        base, final = result.get('baseline') or {}, result.get('final') or {}
        figs = [f'rms_force_residual_n {base.get("rms_force_residual_n", math.nan):.4g} -> '
                f'{final.get("rms_force_residual_n", math.nan):.4g}',
                f'effects {len([e for e in result.get("effects_added") or [] if e.get("category") != "unexplained"])}']
        hold = result.get('holdout')
        if isinstance(hold, Mapping):
            figs.append(f'holdout {hold.get("rms_force_residual_before_n", math.nan):.4g} -> '
                        f'{hold.get("rms_force_residual_after_n", math.nan):.4g} N')
        if result.get('hydraulic_channel_not_fitted'):
            figs.append('hydraulic channel not fitted (no chamber pressures)')
    elif command in ('import', 'play', 'reindex'):
        figs = [_fig(result, 'samples', 'd'), _fig(result, 'messages', 'd')]
    elif command == 'export':
        figs = [f'files {len(result.get("files") or [])}']
    elif command == 'kinematics':
        figs = [f'rows {len(result.get("rows") or [])}']
    elif command == 'plot':
        figs = [f'panels {len(result.get("panels") or [])}']
    for key in ('bag', 'out', 'csv', 'report', 'plot'):
        if result.get(key):
            figs.append(f'{key} {result[key]}')
    return ', '.join(f for f in figs if f)


def _zero(entry: Any) -> bool:
    return isinstance(entry, Mapping) and entry.get('rms') == 0.0 and entry.get('max_abs') == 0.0


def outcome(command: str, result: Mapping[str, Any]) -> tuple[int, str]:
    """(exit code, last line) of a finished command."""
    stops = result.get('safety_stops') or []
    if stops and not result.get('interrupted'):
        first = stops[0]
        what = f'{first.get("source", "?")}/{first.get("event", "?")}' if isinstance(first, Mapping) else str(first)
        more = f' (+{len(stops) - 1} more)' if len(stops) > 1 else ''
        cause = result.get('trip_cause')       # real time: why the first watchdog tripped (rt_cause)
        why = f'; cause {cause["cause"]}: {cause["detail"]}' if isinstance(cause, Mapping) else ''
        return EXIT_FAILED, f'STOPPED: {what}{_at(first)}{more}{why}; {key_figures(command, result)}'.rstrip('; ')
    reason = failure_reason(result)
    if reason is not None:
        figs = key_figures(command, result)
        return EXIT_FAILED, f'FAILED: {reason}' + (f'; {figs}' if figs else '')
    return EXIT_OK, f'ok {key_figures(command, result)}'.rstrip()


def terminal_view(value: Any, key: str = '') -> Any:
    """The result as the terminal shows it: long lists summarised, a comparison's equal signals counted."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if k == 'signals' and isinstance(v, Mapping) and all(isinstance(e, Mapping) for e in v.values()):
                out[k] = _signals_view(v)
            elif _is_counts(v):
                out[k] = _counts_view(v)
            else:
                out[k] = terminal_view(v, str(k))
        return out
    if isinstance(value, (list, tuple)) and len(value) > LIST_HEAD:
        return {'count': len(value), 'first': terminal_view(value[0]), 'last': terminal_view(value[-1]),
                'note': f'{len(value)} entries; the full list with --json or --result FILE.json'}
    if isinstance(value, (list, tuple)):
        return [terminal_view(v) for v in value]
    return value


def _signals_view(signals: Mapping[str, Mapping]) -> dict:
    differing = {k: v for k, v in signals.items() if not _zero(v)}
    worst = sorted(differing.items(), key=lambda kv: -_finite_or_inf(kv[1].get('max_abs')))[:SIGNALS_SHOWN]
    view: dict[str, Any] = {'compared': len(signals), 'equal': len(signals) - len(differing),
                            'differing': len(differing)}
    if worst:       # one line per signal; an infinite max_abs is a NaN in one bag where the other has a value
        view['largest_differences'] = {
            k: f'rms {_num(v.get("rms"))}, max_abs '
               + ('NaN in one bag only' if v.get('max_abs') is None or not math.isfinite(float(v['max_abs']))
                  else _num(v['max_abs'])) for k, v in worst}
    return view


def _num(x: Any) -> str:
    return 'nan' if x is None else f'{float(x):.6g}'


def _is_counts(value: Any) -> bool:
    return (isinstance(value, Mapping) and len(value) > COUNTS_SHOWN
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value.values()))


def _counts_view(counts: Mapping[str, int]) -> dict:
    """A long table of counters in the terminal: its nonzero entries, or (when those are many) their total."""
    nonzero = {k: v for k, v in counts.items() if v}
    note = f'{len(counts)} entries; all with --json or --result FILE.json'
    if len(nonzero) <= LIST_HEAD:
        return {**nonzero, 'zero': f'the other {len(counts) - len(nonzero)}', 'note': note}
    return {'entries': len(counts), 'nonzero': len(nonzero), 'total': sum(nonzero.values()), 'note': note}


def _finite_or_inf(x: Any) -> float:
    if x is None:
        return math.inf
    return float(x) if math.isfinite(float(x)) else math.inf
