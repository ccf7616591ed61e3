"""The error every core configuration raises when it cannot work."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value that cannot work: ``key`` names it (relative to the
    dataclass, e.g. ``drop``), ``message`` says why. The scenario checker prefixes the
    key with its section (``links.drop: must be < 1 (got 1.0)``); a node reports it as
    a parameter."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f'{key}: {message}')


def require(ok: bool, key: str, message: str) -> None:
    """Raise ConfigError(key, message) unless ``ok``."""
    if not ok:
        raise ConfigError(key, message)
