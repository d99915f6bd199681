"""clamp_controller: Velocity PID + model-based feed-forward + velocity estimators + safety supervision."""
from clamp_io.compiled import prefer_fresh_builds

prefer_fresh_builds(__name__, __path__[0])  # before any module of the package: no stale build
