"""User-facing errors: each ends a command with one clear line and a non-zero exit."""
from __future__ import annotations


class SwarmError(Exception):
    """An error a user can cause (bad file, bad flag, missing extra); printed as one line."""


class ProblemError(SwarmError):
    """A coalition-problem file that breaks the format; the message names the field."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


class ConfigError(SwarmError):
    """A scenario/config file with an unknown or ill-typed key; the message names the key."""


class TransportError(SwarmError):
    """A transport that cannot start (port in use, router unreachable); one clear line."""
