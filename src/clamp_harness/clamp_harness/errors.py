"""Errors of the harness package.

Bad input (a ValueError subclass) maps to exit code 2 in the `clamp` command; a run that failed
(`RunFailed`, not a ValueError) maps to exit code 1.
"""


class HarnessError(ValueError):
    """Base class of clamp_harness bad-input errors (bad input is a ValueError)."""


class BagExistsError(HarnessError):
    """The bag directory to record into exists already (nothing is written)."""


class BagFormatError(HarnessError):
    """A bag or MCAP file cannot be read (missing, not a bag, unrecoverable)."""


class TopicError(HarnessError):
    """A topic name or message type is not part of the project's topic table."""


class ConfigError(HarnessError):
    """A run option or parameter-file key is invalid (the message names it)."""


class OutputExistsError(HarnessError):
    """An output to write exists already and `--force` was not given (nothing is written)."""


class OutputKeptError(OSError):
    """The work was done but its output could not be moved into place; the message names where it was kept
    (a failed run, exit 1: not bad input)."""


class RunFailed(RuntimeError):
    """The run itself failed: a node died or timed out, a limit was violated (exit code 1).

    `node` names the node responsible when known.
    """

    def __init__(self, message: str, node: str | None = None) -> None:
        super().__init__(message)
        self.node = node


class Interrupted(RunFailed):
    """The harness received SIGINT/SIGTERM; children were stopped and the bag finalized."""
