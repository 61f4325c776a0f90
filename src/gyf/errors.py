"""Errors that reach the user as one line (the CLI prints them and exits with status 2)."""


class UserError(Exception):
    """A problem with the user's input."""


class PolicyLoadError(UserError):
    """A policy file that is missing or does not fit the task."""
