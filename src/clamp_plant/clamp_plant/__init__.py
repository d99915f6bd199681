"""clamp_plant: Knee-lever clamp plant: kinematics, dynamics, clamping, actuators, effects, reduced model."""
from clamp_io.compiled import prefer_fresh_builds

prefer_fresh_builds(__name__, __path__[0])  # before any module of the package: no stale build
