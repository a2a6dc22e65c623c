"""The errors a user can cause, in one place. Each message is one line: where, what value, what is allowed.

The CLI prints any :class:`UserError` as one line (``--debug``: the traceback); the Python API raises
them. No other exception is expected from bad input.
"""


class UserError(Exception):
    """Bad input or an impossible request, reported to the user as one line."""


class ParameterError(UserError, ValueError):
    """A parameter value is outside what the model allows; the message names the field."""


class SimulationError(UserError, ValueError):
    """A simulation request the integrator cannot honour (unstable dt, non-float64 state, ...)."""


class ConfigError(UserError, ValueError):
    """A sweep file is malformed; the message is one line: source, key, value, what is allowed."""


class OutputError(UserError, OSError):
    """An output path cannot be written (or holds another sweep's results); the message names it."""
