"""Error classes of clamp_analysis (all derived from ValueError: bad input)."""
from __future__ import annotations


class AnalysisError(ValueError):
    """Base error of the analysis package."""


class MeasurementError(AnalysisError):
    """A measurement CSV or its sidecar is malformed; names the row (0-based data row and file line) and column."""

    def __init__(self, message: str, row: int | None = None, column: str | None = None):
        where = []
        if row is not None:
            where.append(f'row {row} (line {row + 2})')
        if column is not None:
            where.append(f'column {column!r}')
        super().__init__((', '.join(where) + ': ' if where else '') + message)
        self.row = row
        self.column = column


class FitError(AnalysisError):
    """A fit could not be set up (bad candidate, too few samples, bad bounds)."""


class ModelFileError(AnalysisError):
    """Raised by the analysis side when a fitted-model file cannot be written."""
