"""clamp_reference: zoned velocity reference profile generator (pure cores; thin node in node.py)."""
from clamp_io.compiled import prefer_fresh_builds

prefer_fresh_builds(__name__, __path__[0])  # before any module of the package: no stale build

from .errors import MarginError, ProfileError, ReferenceError, ScenarioError
from .margins import Margins, ZoneMargin, closing_margins
from .profile import PHASES, MachineLimits, ProfileGenerator, ProfileParams, Reference, phase_code

__all__ = ['MachineLimits', 'MarginError', 'Margins', 'PHASES', 'ProfileError', 'ProfileGenerator', 'ProfileParams',
           'Reference', 'ReferenceError', 'ScenarioError', 'ZoneMargin', 'closing_margins', 'phase_code']
