"""Exception types shared by every stage.

`UserError` is the base of every error caused by the user's input (config, files, command
line). The CLI prints such errors as one line (`error: <message>`) and exits with status 2,
without a traceback. Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations


class UserError(Exception):
    """An error in the user's input; its message is one line that says what to fix."""


class ConfigError(UserError):
    """An invalid configuration value or key; the message names the full dotted key."""
