"""Exception classes of clamp_io. Every error is a ValueError (bad input) and names what was wrong."""


class IoError(ValueError):
    """Base of every clamp_io error."""


class ConverterConfigError(IoError):
    """An ADC/DAC was configured with an unsupported resolution or an empty range."""


class NonFiniteValueError(IoError):
    """A signal that must be finite was NaN or infinite; the message names the signal."""

    def __init__(self, signal_name: str, value: float):
        self.signal_name = signal_name
        self.value = value
        super().__init__(f'{signal_name} must be finite, got {value!r}')


class TelegramError(IoError):
    """A telegram could not be built or decoded (bad seq/tick, too few values)."""


class ParamError(IoError):
    """A parameter value was unknown, of the wrong type or out of range; the message names the key."""


class ParamFileError(ParamError):
    """A ROS parameter YAML file was missing or malformed; the message names the file."""


class TopicError(IoError):
    """An unknown topic, field or QoS profile name was asked for."""


class RackConfigError(IoError):
    """The I/O rack was configured inconsistently or stepped with bad arguments."""


class CdrError(IoError):
    """A serialized message could not be read or written (wrong encapsulation, truncated, wrong sizes)."""
