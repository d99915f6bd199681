"""`clamp plot BAG [BAG ...] --out FILE.png`: the plots a clamp engineer reads first, from recorded bags.

Panels: crosshead speed vs position on the closing stroke with the zone limits (mold protection, die kiss:
machine spec `profile`) and the reference profile; position, velocity, valve, chamber pressures and forces vs
time; clamp force vs position near the lock; with two bags, both overlaid and their velocity difference on
the common ticks. Beside the PNG, `FILE.json` holds every series drawn (the exact points), each panel's axes
and labels, the zone limits and `complete` (all bags complete), so what the figure shows can be checked.

True signals (/plant/state, /plant/forces) are drawn where the bag has them; a measurement bag (`clamp
import`) has none: its position is the sampled one (/plant/analog) and its velocity the central difference.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from clamp_io import topics as tp

from .errors import BagFormatError

MAX_POINTS = 4000          # a series longer than this is drawn (and stored) at a stride
LOCK_WINDOW_M = 0.02       # clamp force vs position: the last 20 mm of the closing stroke
_STATE, _ANALOG, _FORCES, _VALVE, _SETPOINT = (t.name for t in (tp.PLANT_STATE, tp.PLANT_ANALOG, tp.PLANT_FORCES,
                                                                 tp.IO_VALVE, tp.REFERENCE_SETPOINT))


def _col(table: dict, topic: str, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    entry = table.get(topic)
    if entry is None or name not in entry['columns'] or not len(entry['stamps_ns']):
        return None
    return entry['stamps_ns'] / 1e9, entry['columns'][name]


def bag_signals(bag: str | Path) -> dict[str, Any]:
    """The signals of one bag the plots draw: {name: (t_s, values)} and where they came from."""
    from .bags import bag_complete, topic_table  # noqa: PLC0415
    table = topic_table(bag, [_STATE, _ANALOG, _FORCES, _VALVE, _SETPOINT])
    sig: dict[str, Any] = {}
    q = _col(table, _STATE, 'crosshead/position')
    v = _col(table, _STATE, 'crosshead/velocity')
    source = 'true (/plant/state)'
    if q is None:
        q = _col(table, _ANALOG, 'crosshead_position_m')
        if q is None:
            raise BagFormatError(f'bag {bag}: neither /plant/state nor /plant/analog: nothing to plot')
        source = 'sampled (/plant/analog)'
        v = (q[0], np.gradient(q[1], q[0])) if q[0].size > 1 else (q[0], np.zeros_like(q[1]))
    sig['position_m'], sig['velocity_mps'] = q, v
    for name, topic, field in (('v_ref_mps', _SETPOINT, 'v_ref_mps'), ('valve_v', _VALVE, 'valve_v'),
                               ('p_a_pa', _ANALOG, 'p_a_pa'), ('p_b_pa', _ANALOG, 'p_b_pa'),
                               ('cylinder_force_n', _ANALOG, 'cylinder_force_n'),
                               ('clamp_force_n', _FORCES, 'clamp_force_n')):
        got = _col(table, topic, field)
        if got is not None and np.isfinite(got[1]).any():
            sig[name] = got
    ticks = table.get(_STATE, table.get(_ANALOG))
    sig['_source'] = source
    sig['_complete'] = bag_complete(bag)
    sig['_ticks'] = None if ticks is None else np.rint(ticks['stamps_ns'] / 1e6).astype(np.int64)
    return sig


def _stride(n: int) -> int:
    return max(1, math.ceil(n / MAX_POINTS))


def _series(label: str, bag: str, x: np.ndarray, y: np.ndarray, xname: str, yname: str) -> dict:
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    s = _stride(x.size)
    return {'label': label, 'bag': bag, 'x': x[::s].tolist(), 'y': y[::s].tolist(), 'stride': s,
            'x_quantity': xname, 'y_quantity': yname}


def _on_grid(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    return np.interp(t_dst, t_src, values, left=np.nan, right=np.nan) if t_src.size else np.full(t_dst.size, np.nan)


def plot_panels(bags: Sequence[str | Path], spec=None) -> dict[str, Any]:
    """The figure as data: panels (title, axis labels, series, limit lines) for the bags given."""
    from clamp_plant.spec import MachineSpec  # noqa: PLC0415
    spec = spec if spec is not None else MachineSpec.load()
    pl = spec.profile
    names = [str(b) for b in bags]
    sigs = [bag_signals(b) for b in bags]
    label = (lambda i: Path(names[i]).name) if len(bags) > 1 else (lambda i: '')
    panels: list[dict] = []
    # the die-kiss limit applies until die-kiss contact (summary.die_kiss_contact_index, of the first bag with a
    # clamp force); after contact the toggle stretches the clamp chain and no zone limit applies
    contact_q = next((q for q in (_contact_position(s) for s in sigs) if q is not None), None)
    end_q = contact_q if contact_q is not None and contact_q < pl.die_kiss_position_m else 0.0
    zone = {'x': [pl.mold_protection_start_m, pl.die_kiss_position_m, end_q],     # drawn as steps ('post')
            'y': [pl.mold_protection_speed_mps, pl.die_kiss_speed_mps, pl.die_kiss_speed_mps]}
    until = (f'until die-kiss contact at {contact_q:.3f} m' if contact_q is not None
             else 'to the end (no clamp force recorded: contact unknown)')
    vq = {'title': 'crosshead speed vs position (closing) with the zone limits', 'xlabel': 'crosshead position q [m]',
          'ylabel': 'closing speed -dq/dt [m/s]', 'invert_x': True, 'series': [],
          'die_kiss_contact_m': contact_q,
          'limits': [{'label': f'mold protection <= {pl.mold_protection_speed_mps:g} m/s from '
                               f'{pl.mold_protection_start_m:g} m; die kiss <= {pl.die_kiss_speed_mps:g} m/s from '
                               f'{pl.die_kiss_position_m:g} m {until}', 'x': zone['x'], 'y': zone['y']}]}
    for i, s in enumerate(sigs):
        tq, q = s['position_m']
        tv, v = s['velocity_mps']
        closing = _closing_mask(q, _on_grid(tv, v, tq))
        vq['series'].append(_series(f'{label(i)} speed ({s["_source"]})'.strip(), names[i], q[closing],
                                    -_on_grid(tv, v, tq)[closing], 'position_m', 'closing_speed_mps'))
        if 'v_ref_mps' in s:
            tr, vr = s['v_ref_mps']
            qr = _on_grid(tq, q, tr)
            mask = _closing_mask(qr, vr)
            vq['series'].append(_series(f'{label(i)} reference profile'.strip(), names[i], qr[mask], -vr[mask],
                                        'position_m', 'closing_speed_mps'))
    panels.append(vq)
    for key, title, ylabel, scale in (
            ('position_m', 'crosshead position', 'q [m]', 1.0),
            ('velocity_mps', 'crosshead velocity (and reference)', 'dq/dt [m/s]', 1.0),
            ('valve_v', 'valve command at the valve', 'valve [V]', 1.0),
            ('pressures', 'chamber pressures', 'pressure [bar]', 1e-5),
            ('forces', 'forces', 'force [kN]', 1e-3)):
        panel = {'title': f'{title} vs time', 'xlabel': 'time t [s]', 'ylabel': ylabel, 'series': [], 'limits': [],
                 'scale': scale}
        wanted = {'pressures': ('p_a_pa', 'p_b_pa'), 'forces': ('cylinder_force_n', 'clamp_force_n'),
                  'velocity_mps': ('velocity_mps', 'v_ref_mps')}.get(key, (key,))
        for i, s in enumerate(sigs):
            for name in wanted:
                if name in s:
                    t, y = s[name]
                    panel['series'].append(_series(f'{label(i)} {name}'.strip(), names[i], t, y * scale, 't_s',
                                                   name))
        if panel['series']:
            panels.append(panel)
    lock = {'title': f'clamp force vs position near the lock (last {LOCK_WINDOW_M * 1e3:g} mm)',
            'xlabel': 'crosshead position q [mm]', 'ylabel': 'clamp force [kN]', 'invert_x': True, 'series': [],
            'limits': [{'label': f'nominal clamp force {spec.clamping.max_clamp_force_n / 1e3:g} kN',
                        'x': [LOCK_WINDOW_M * 1e3, 0.0], 'y': [spec.clamping.max_clamp_force_n / 1e3] * 2}]}
    for i, s in enumerate(sigs):
        if 'clamp_force_n' in s:
            tq, q = s['position_m']
            tf, f = s['clamp_force_n']
            qf = _on_grid(tq, q, tf)
            near = qf <= LOCK_WINDOW_M
            lock['series'].append(_series(f'{label(i)} clamp force'.strip(), names[i], qf[near] * 1e3,
                                          f[near] * 1e-3, 'position_mm', 'clamp_force_kn'))
    if lock['series']:
        panels.append(lock)
    if len(sigs) == 2:
        (ta, va), (tb, vb) = sigs[0]['velocity_mps'], sigs[1]['velocity_mps']
        common, ia, ib = np.intersect1d(np.rint(ta * 1e6).astype(np.int64), np.rint(tb * 1e6).astype(np.int64),
                                        return_indices=True)
        diff = va[ia] - vb[ib]
        panels.append({'title': f'velocity difference {Path(names[0]).name} - {Path(names[1]).name}',
                       'xlabel': 'time t [s]', 'ylabel': 'difference [m/s]', 'limits': [],
                       'series': [_series('velocity difference', f'{names[0]} - {names[1]}', common / 1e6, diff,
                                          't_s', 'velocity_difference_mps')],
                       'max_abs_difference': float(np.max(np.abs(diff))) if diff.size else None})
    return {'bags': names, 'panels': panels, 'sources': {n: s['_source'] for n, s in zip(names, sigs)},
            'complete': all(s['_complete'] is not False for s in sigs),
            'bags_complete': {n: s['_complete'] for n, s in zip(names, sigs)}}


def _contact_position(sig: dict) -> float | None:
    """Crosshead position at die-kiss contact of one bag (None: the bag records no clamp force)."""
    from .summary import die_kiss_contact_index  # noqa: PLC0415
    if 'clamp_force_n' not in sig:
        return None
    tf, f = sig['clamp_force_n']
    i = die_kiss_contact_index(f)
    if i >= f.size:
        return None
    tq, q = sig['position_m']
    return float(np.interp(tf[i], tq, q))


def _closing_mask(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The samples of the (first) closing stroke: moving towards closed, before the lowest position."""
    if q.size == 0:
        return np.zeros(0, bool)
    end = int(np.nanargmin(q)) + 1
    mask = np.zeros(q.size, bool)
    mask[:end] = np.isfinite(v[:end]) & (v[:end] <= 0.0)
    return mask


def draw(figure: dict, out_png: Path) -> None:
    """Draw the panels of `figure` (exactly the stored points) into a PNG."""
    import matplotlib  # noqa: PLC0415
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415
    panels = figure['panels']
    cols = 2
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(14, 3.6 * rows), squeeze=False)
    for ax, panel in zip(axes.flat, panels):
        for line in panel['limits']:
            ax.step(line['x'], line['y'], where='post', color='red', linestyle='--', linewidth=1.2,
                    label=line['label'])
        for s in panel['series']:
            ax.plot(s['x'], s['y'], linewidth=0.9, label=s['label'])
        ax.set_title(panel['title'], fontsize=10)
        ax.set_xlabel(panel['xlabel'])
        ax.set_ylabel(panel['ylabel'])
        if panel.get('invert_x'):
            ax.invert_xaxis()
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc='best')
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(', '.join(Path(b).name for b in figure['bags'])
                 + ('' if figure['complete'] else '  (INCOMPLETE run)'), fontsize=11)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)


def plot(bags: Sequence[str | Path], out_png: str | Path, force: bool = False) -> dict[str, Any]:
    """`clamp plot`: the PNG and its JSON (same name, .json), both written staged. Returns the summary."""
    from .errors import ConfigError  # noqa: PLC0415
    from .outputs import check_target, staged, write_json  # noqa: PLC0415
    out_png = Path(out_png)
    if out_png.suffix.lower() != '.png':
        raise ConfigError(f'--out {out_png}: the figure is written as PNG; name it FILE.png')
    if not bags:
        raise ConfigError('plot: give at least one BAG')
    if len(bags) > 2:
        raise ConfigError(f'plot: one bag, or two to overlay; got {len(bags)}')
    out_json = out_png.with_suffix('.json')
    for target in (out_png, out_json):
        check_target(target, force, '--out')
    for bag in bags:
        if not Path(bag).is_dir():
            raise BagFormatError(f'bag {bag} does not exist')
    figure = plot_panels(bags)
    with staged(out_png, force, '--out') as tmp:
        draw(figure, tmp)
    write_json(out_json, {'png': str(out_png), **figure}, figure['complete'], force, '--out')
    return {'out': str(out_png), 'json': str(out_json), 'bags': figure['bags'], 'complete': figure['complete'],
            'panels': [p['title'] for p in figure['panels']]}


def plot_tuning(summary: dict, out_png: str | Path, force: bool = False) -> dict[str, Any]:
    """`clamp tune --plot`: the cycle duration and each deceleration point's margin per cycle (PNG + JSON)."""
    from .outputs import check_target, staged, write_json  # noqa: PLC0415
    out_png = Path(out_png)
    out_json = out_png.with_suffix('.json')
    for target in (out_png, out_json):
        check_target(target, force, '--plot')
    cycles = summary.get('cycles') or []
    k = list(range(1, len(cycles) + 1))
    duration = {'title': 'cycle-to-cycle tuning: duration', 'xlabel': 'cycle', 'ylabel': 'duration [s]',
                'limits': [], 'series': [{'label': 'duration_s', 'bag': None, 'x': k,
                                          'y': [c.get('duration_s') for c in cycles], 'stride': 1,
                                          'x_quantity': 'cycle', 'y_quantity': 'duration_s'}]}
    names = sorted({n for c in cycles for n in (c.get('margins_m') or {})})
    margins = {'title': 'margins of the deceleration points', 'xlabel': 'cycle', 'ylabel': 'margin [mm]',
               'limits': [], 'series': [{'label': n, 'bag': None, 'x': k,
                                         'y': [1e3 * (c.get('margins_m') or {}).get(n, math.nan) for c in cycles],
                                         'stride': 1, 'x_quantity': 'cycle', 'y_quantity': f'{n}_margin_mm'}
                                        for n in names]}
    figure = {'bags': [], 'panels': [duration, margins], 'complete': not summary.get('interrupted')}
    with staged(out_png, force, '--plot') as tmp:
        draw(figure, tmp)
    write_json(out_json, {'png': str(out_png), **figure}, figure['complete'], force, '--plot')
    return {'out': str(out_png), 'json': str(out_json)}


def residual_waterfall(summary: dict) -> dict[str, Any]:
    """The figure (as data) of a validation: per channel, the RMS residual from the baseline through each added
    effect, in the order added; the actuator channel in the model its headline figure comes from."""
    channels = summary.get('channels') or {}
    panels = []
    for ch in ('mechanics', 'actuator'):
        info = channels.get(ch) or {}
        model = info.get('model', 'thesis') if ch == 'actuator' else None
        steps = [e for e in summary.get('effects_added') or [] if e.get('channel') == ch
                 and e.get('category') != 'unexplained' and (ch != 'actuator' or e.get('actuator_model') == model)]
        start = info.get('untuned_hydraulic') if model == 'hydraulic' else info.get('before')
        labels = ['baseline' if model != 'hydraulic' else 'untuned hydraulic'] + [e['name'] for e in steps]
        values = [start] + [e.get('rms_residual_n') for e in steps]
        after = info.get('after')       # the headline figure: after the final (joint) refit of the effects added;
        #                                  a bar of its own when it differs visibly (0.1 %) from the last effect's
        if isinstance(after, (int, float)) and values[-1] is not None and not math.isclose(after, values[-1],
                                                                                            rel_tol=1e-3):
            labels.append('joint refit (headline)' if model == 'hydraulic' else 'final refit (headline)')
            values.append(after)
        title = f'{ch} channel' + (f' ({model} actuator: the headline figure)' if model else '')
        panels.append({'title': f'residual waterfall, {title}', 'xlabel': 'effect added (in order)',
                       'ylabel': 'RMS force residual [N] (fit recordings)', 'limits': [], 'bars': True,
                       'series': [{'label': 'rms_residual_n', 'bag': None, 'x': labels, 'y': values, 'stride': 1,
                                   'x_quantity': 'effect', 'y_quantity': 'rms_residual_n'}]})
    return {'bags': summary.get('recordings', []), 'panels': panels, 'complete': not summary.get('interrupted')}


def write_waterfall(summary: dict, out_png: Path) -> Path:
    """The residual waterfall as PNG + JSON (the report folder is staged by the caller)."""
    import matplotlib  # noqa: PLC0415
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415
    figure = residual_waterfall(summary)
    fig, axes = plt.subplots(1, len(figure['panels']), figsize=(13, 4.5), squeeze=False)
    for ax, panel in zip(axes.flat, figure['panels']):
        s = panel['series'][0]
        y = [math.nan if v is None else v for v in s['y']]
        ax.bar(range(len(y)), y, color=['grey'] + ['tab:blue'] * (len(y) - 1))
        ax.set_xticks(range(len(y)), s['x'], rotation=30, ha='right', fontsize=8)
        ax.set_title(panel['title'], fontsize=10)
        ax.set_xlabel(panel['xlabel'])
        ax.set_ylabel(panel['ylabel'])
        ax.grid(True, axis='y', alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    from .jsonout import plain  # noqa: PLC0415
    import json  # noqa: PLC0415
    out_png.with_suffix('.json').write_text(json.dumps({'png': out_png.name, **plain(figure)}, indent=2) + '\n')
    return out_png
