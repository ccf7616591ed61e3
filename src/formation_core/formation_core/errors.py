"""The error every core configuration raises when it cannot work."""

from __future__ import annotations


class ConfigError(ValueError):
    """Configuration values that cannot work: ``problems`` lists (key, why) for each, the
    key relative to the dataclass (e.g. ``drop``); ``key`` and ``message`` are the first.
    The scenario checker prefixes each key with its section (``links.drop: must be in
    [0, 1) (got 1)``); a node reports it as a parameter."""

    def __init__(self, key: str, message: str,
                 problems: list[tuple[str, str]] | None = None) -> None:
        self.key = key
        self.message = message
        self.problems = problems or [(key, message)]
        super().__init__('; '.join(f'{k}: {m}' for k, m in self.problems))


def require(ok: bool, key: str, message: str) -> None:
    """Raise ConfigError(key, message) unless ``ok``."""
    if not ok:
        raise ConfigError(key, message)


class Requirements:
    """Checks every rule of a configuration, then raises one ConfigError naming each
    broken one (so that a file's every problem is reported at once)::

        check = Requirements()
        check(self.delay >= 0.0, 'delay', 'must be >= 0')
        check.done()
    """

    def __init__(self) -> None:
        self.broken: list[tuple[str, str]] = []

    def __call__(self, ok: bool, key: str, message: str) -> bool:
        """Record ``message`` against ``key`` unless ``ok``; returns ``ok``."""
        if not ok:
            self.broken.append((key, message))
        return ok

    def done(self) -> None:
        """Raise one ConfigError listing every broken requirement, if any."""
        if self.broken:
            raise ConfigError(self.broken[0][0], self.broken[0][1], self.broken)
