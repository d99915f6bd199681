"""Errors of clamp_reference: every bad input names the offending parameter."""


class ReferenceError(ValueError):
    """Base class of clamp_reference errors (bad input is a ValueError)."""


class ProfileError(ReferenceError):
    """A profile parameter is out of range or cannot be met by the machine / the zones.

    ``parameter`` holds the name of the offending parameter (the message names it too).
    """

    def __init__(self, parameter: str, message: str):
        self.parameter = parameter
        super().__init__(f'profile parameter {parameter!r}: {message}')


class ScenarioError(ReferenceError):
    """Unknown scenario name."""


class MarginError(ReferenceError):
    """A recorded run handed to the margin computation is malformed (names the array)."""
