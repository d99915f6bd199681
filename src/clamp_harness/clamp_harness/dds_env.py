"""The DDS environment of a graph run: a reserved ROS_DOMAIN_ID, the Fast DDS profile (loopback UDP, no SHM) and the
environment of the nodes and the harness. Moved out of launcher.py."""
from __future__ import annotations

import fcntl
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Mapping

from .errors import ConfigError, RunFailed

DOMAIN_LOCK_DIR = Path('/tmp')


# ------------------------------------------------------------------------------------ domain ids
@contextmanager
def reserved_domain_id(preferred: int | None = None) -> Iterator[int]:
    """A ROS_DOMAIN_ID in 1..100 (from the PID) held by an flock for the duration of the run.

    `preferred` (e.g. the domain of a graph that runs already) is used as is, without a lock.
    """
    if preferred is not None:
        yield int(preferred)
        return
    start = os.getpid() % 100 + 1
    for offset in range(100):
        candidate = (start - 1 + offset) % 100 + 1
        path = DOMAIN_LOCK_DIR / f'clamp_ros_domain_{candidate}.lock'
        handle = path.open('a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield candidate
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise RunFailed('no free ROS_DOMAIN_ID in 1..100 (100 clamp runs in parallel?)')


# Fast DDS profile of the graph's participants (nodes and harness): UDPv4 on loopback, discovery by unicast to
# 127.0.0.1, no shared-memory transport (the file says why: a SIGKILLed peer stalled a survivor's writer 1 s on CI).
# rmw_fastrtps adds SHM itself under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so the range is SYSTEM_DEFAULT
# (rmw leaves the profile alone) and the profile confines discovery and traffic to the host.
GRAPH_DDS_PROFILE = Path(__file__).with_name('data') / 'fastdds_graph.xml'


def graph_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='SYSTEM_DEFAULT',
               FASTRTPS_DEFAULT_PROFILES_FILE=str(GRAPH_DDS_PROFILE), PYTHONUNBUFFERED='1')
    # ROS_LOCALHOST_ONLY is deprecated in Jazzy (a warning per process) and would make rmw add SHM again;
    # static peers are the profile's.
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('ROS_STATIC_PEERS', None)
    return env


@contextmanager
def _environment_domain() -> Iterator[int]:
    """The ROS_DOMAIN_ID of this process's environment (0 when unset): the domain of a graph the user started."""
    text = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
    if not text.isdigit() or not 0 <= int(text) <= 232:
        raise ConfigError(f'ROS_DOMAIN_ID must be a whole number in 0..232, got {text!r}')
    yield int(text)


@contextmanager
def _harness_environment(env: Mapping[str, str]) -> Iterator[None]:
    keys = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS',
            'FASTRTPS_DEFAULT_PROFILES_FILE')
    saved = {k: os.environ.get(k) for k in keys}
    try:
        for key in keys:
            if key in env:
                os.environ[key] = env[key]
            else:
                os.environ.pop(key, None)
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
