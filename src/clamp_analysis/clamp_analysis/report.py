"""Report plots in the thesis's forms (matplotlib, Agg): force over time (Fig 3-8/3-9), residual vs position,
residual autocorrelation with the 99 % band (MATLAB resid), for both channels, before and after."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import candidates as cand_mod
from .residuals import whiteness


def write_plots(report_dir, preps, hpreps, spec, model, log=lambda m: None, decimation: int = 50,
                actuator_headline: str = 'thesis', hydraulic_theta: dict | None = None):
    """Per recording and channel: force comparison, residual vs position, residual autocorrelation. The actuator
    plots draw the thesis-actuator fit; when the headline actuator figure is another model's
    (`actuator_headline`), the title says so, and with `hydraulic_theta` (the hydraulic parameters the headline
    figure comes from) that model's replayed force, residual and autocorrelation are drawn too (green)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    report_dir = Path(report_dir)
    files = []
    for p in list(preps) + list(hpreps):
        tag = 'fit' if p in preps else 'holdout'
        for ch in ('mechanics', 'actuator'):
            f0 = cand_mod.model_force(p, spec, ch, [])
            f1 = cand_mod.model_force(p, spec, ch, model[ch])
            r0, r1 = p.force_n - f0, p.force_n - f1
            fig, ax = plt.subplots(3, 1, figsize=(10, 10))
            ax[0].plot(p.t_s, p.force_n / 1e3, 'k', lw=1, label='measured (p_A A_A - p_B A_B)')
            ax[0].plot(p.t_s, f0 / 1e3, 'r--', lw=1, label='thesis model')
            ax[0].plot(p.t_s, f1 / 1e3, 'b', lw=1,
                       label='fitted model' + (' (thesis actuator)' if ch == 'actuator' else ''))
            rh = None
            if ch == 'actuator' and hydraulic_theta:
                from . import hydraulic_channel
                fh = p.smooth(hydraulic_channel.cached_replay(p, spec, hydraulic_theta)[0])
                rh = p.force_n - fh
                ax[0].plot(p.t_s, fh / 1e3, 'g', lw=1, label='hydraulic model, fitted (the headline figure)')
            ax[0].set_xlabel('t [s]')
            ax[0].set_ylabel('cylinder force [kN]')
            note = ''
            if ch == 'actuator' and actuator_headline != 'thesis':
                note = (f'\nthesis-actuator fit (blue); the headline actuator figure is the {actuator_headline} model'
                        + (' (green)' if rh is not None else ' (residual_waterfall.png)'))
            ax[0].set_title(f'{p.recording_id} ({tag}) {ch} channel: force comparison (cf. Fig 3-8/3-9){note}',
                            fontsize=9)
            ax[0].legend(fontsize=8)
            m = p.mask
            ax[1].plot(p.q_m[m], r0[m] / 1e3, 'r.', ms=1, label='residual, thesis model')
            ax[1].plot(p.q_m[m], r1[m] / 1e3, 'b.', ms=1, label='residual, fitted model')
            if rh is not None:
                ax[1].plot(p.q_m[m], rh[m] / 1e3, 'g.', ms=1, label='residual, hydraulic model (headline)')
            ax[1].set_xlabel('crosshead position q [m]')
            ax[1].set_ylabel('residual [kN]')
            ax[1].legend(fontsize=8)
            curves = [(r0, 'r', 'before'), (r1, 'b', 'after')] + ([(rh, 'g', 'after, hydraulic model')]
                                                                  if rh is not None else [])
            for r, c, lab in curves:
                w = whiteness(r[m], 20, decimation)
                lags = np.arange(w['acf'].size) * decimation
                ax[2].stem(lags, w['acf'], linefmt=c + '-', markerfmt=c + 'o', basefmt='k-', label=lab)
                ax[2].axhline(w['band'], color='g', ls=':')
                ax[2].axhline(-w['band'], color='g', ls=':')
            ax[2].set_xlabel('lag [ms]')
            ax[2].set_ylabel('residual autocorrelation')
            ax[2].legend(fontsize=8)
            fig.tight_layout()
            fn = report_dir / f'{p.recording_id}_{ch}.png'
            fig.savefig(fn, dpi=90)
            plt.close(fig)
            files.append(str(fn))
    log(f'{len(files)} plots written to {report_dir}')
    return files
