"""clamp_io: I/O rack: 12-bit ADC/DAC, 1 kHz telegrams with the 1 ms delay scheme, the topic table of the project."""
from .compiled import prefer_fresh_builds

prefer_fresh_builds(__name__, __path__[0])  # before any module of the package: no stale build
