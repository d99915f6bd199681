"""Errors of the plant package: every bad input names what was wrong."""


class PlantError(ValueError):
    """Base class of clamp_plant errors (bad input is a ValueError)."""


class SpecError(PlantError):
    """The machine specification is missing a key or holds a non-physical value."""


class AssemblyError(PlantError):
    """The knee-lever cannot assemble at the requested crosshead position."""


class StateError(PlantError):
    """The plant state left its valid range (outside the stroke, non-finite)."""


class EffectError(PlantError):
    """An effect was configured with an invalid parameter."""
