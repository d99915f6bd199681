"""Exception classes of clamp_controller. Every error is a ValueError (bad input) naming what was wrong."""


class ControllerError(ValueError):
    """Base of every clamp_controller error."""


class PidError(ControllerError):
    """Invalid PID gains or step arguments (the message names the gain)."""


class EstimatorError(ControllerError):
    """Invalid velocity-estimator configuration, e.g. an unstable forward-Euler discretisation."""


class FeedforwardError(ControllerError):
    """The feed-forward could not be built from the given model / gains."""


class SupervisorError(ControllerError):
    """Invalid supervisor limits."""


class ControllerParamError(ControllerError):
    """A controller parameter was unknown, of the wrong type or out of range (names the key)."""


class TelegramLayoutError(ControllerError):
    """A Float64MultiArray telegram had the wrong length or an unknown phase code."""
