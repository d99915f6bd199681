"""Parameter table of clamp_analysis: (name, type, default, unit, range, description).

Used by `validate.ValidationSettings` (validated there) and by the CLI for help texts.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Param:
    name: str
    type: type
    default: object
    unit: str
    range: tuple
    description: str


PARAMS = (
    Param('filter_cutoff_hz', float, 40.0, 'Hz', (1.0, 400.0),
          'zero-phase Butterworth low-pass applied to the measured force before the residual'),
    Param('savgol_window_s', float, 0.031, 's', (0.005, 0.5), 'Savitzky-Golay window for velocity/acceleration'),
    Param('savgol_order', int, 3, '-', (2, 6), 'Savitzky-Golay polynomial order'),
    Param('min_speed_mps', float, 0.0, 'm/s', (0.0, 1.0), 'samples slower than this are excluded from the fit'),
    Param('min_relative_gain', float, 0.01, '-', (0.0, 0.5),
          'minimum cross-validated residual-variance reduction per added parameter (fraction of the current '
          'variance, beside the BIC-like penalty) to add an effect'),
    Param('max_effects', int, 6, '-', (1, 14), 'maximum number of effects added by the loop'),
    Param('whiteness_fraction', float, 0.05, '-', (0.0, 1.0),
          'residual counts as white when at most this fraction of lags 1..max_lag lies outside the 99 % band'),
    Param('max_lag', int, 25, 'samples', (5, 500), 'lags examined by the whiteness test (after decimation)'),
    Param('decimation', int, 10, '-', (1, 100), 'residual decimation for statistics and fitting (1 kHz / N)'),
    Param('bic_weight', float, 1.0, '-', (0.0, 10.0), 'weight of the BIC-like penalty per extra parameter'),
)

DEFAULTS = {p.name: p.default for p in PARAMS}
