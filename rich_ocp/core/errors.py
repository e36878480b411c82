"""Exception types shared by every stage.

`UserError` is the base of every error caused by the user's input (config, files, command
line). The CLI prints such errors as one line (`error: <message>`) and exits with status 2,
without a traceback. `StageFailure` is a stage whose computation ran but failed (e.g. an
optimisation the solver cannot solve): one line too, exit status 3, and no outputs are
published. Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations


class UserError(Exception):
    """An error in the user's input; its message is one line that says what to fix."""


class ConfigError(UserError):
    """An invalid configuration value or key; the message names the full dotted key."""


class StageFailure(UserError):
    """A stage's computation failed (e.g. the solver found no solution); the message is one
    line with the reason. The CLI exits with status 3 and publishes no outputs."""

    exit_code = 3
