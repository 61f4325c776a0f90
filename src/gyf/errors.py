"""Errors that reach the user as one line (the CLI prints them and exits with status 2)."""


class UserError(Exception):
    """A problem with the user's input."""


class ConfigError(Exception):
    """A config field out of its range, raised by the config itself when it is built.

    ``owner`` is the config class and ``field`` the field's name, so that the CLI can name the
    flag (``--env.sim.action-delay-s``) the value came from."""

    def __init__(self, owner: type, field: str, message: str):
        super().__init__(f"{field} {message}")
        self.owner, self.field, self.message = owner, field, message


class PolicyLoadError(UserError):
    """A policy file that is missing or does not fit the task."""
