"""clamp_harness: In-process loop, ROS 2 launcher, bags, playback, tuning and the clamp CLI."""
from clamp_io.compiled import prefer_fresh_builds

prefer_fresh_builds(__name__, __path__[0])  # before any module of the package: no stale build
