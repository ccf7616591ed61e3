"""The DDS a flight runs on, behind one seam: what formation configures, how a short-lived
process joins without leaving anything behind, and what dead processes leave to clean.

``current()`` is the transport of the environment's ``RMW_IMPLEMENTATION``. Fast DDS
(``rmw_fastrtps_cpp``, Jazzy's default and the one the pip wheels ship) is the one
implementation today (:mod:`formation_tools.transport.fastdds`). Any other RMW (Cyclone,
Zenoh, where a user's install has one) gets :class:`Unconfigured`: formation writes no
profile for it, says so where the flight asks for a Fast DDS setting (``--heartbeat``),
and cleans nothing. Supporting one properly is one module beside ``fastdds`` with a class
that has the parts of :class:`Transport`, named in ``TRANSPORTS``.
"""

from __future__ import annotations

import contextlib
import importlib
import os
from collections.abc import Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

__all__ = ['CONFIGURATION_ENVS', 'DEFAULT_RMW', 'DISCOVERY_RANGE_ENV', 'RMW_ENV', 'TRANSPORTS', 'Transport',
           'Unconfigured', 'current']

from formation_tools.transport.environment import DEFAULT_RMW, DISCOVERY_RANGE_ENV, RMW_ENV


class Transport(Protocol):
    """What formation needs of a DDS implementation."""

    @property
    def rmw(self) -> str:
        """The RMW implementation's package name."""

    @property
    def configuration_envs(self) -> tuple[str, ...]:
        """The variables that carry its configuration: a shell joining a flight copies them,
        and the ros2 CLI daemon keeps one view per combination of them."""

    def configure(self, participants: int, discovery_range: str, run_dir: Path, env: dict[str, str],
                  heartbeat: float | None = None) -> tuple[Path | None, str]:
        """Set up a flight of ``participants`` processes: write what it needs into
        ``run_dir`` and point ``env`` at it; (that file or None, a warning or '')."""

    def as_visitor(self) -> AbstractContextManager[None]:
        """A block in which a short-lived participant is created so that it leaves nothing
        a later process would trip over."""

    def held(self) -> frozenset[str]:
        """The resources this process's participants hold now (kept by :meth:`release`)."""

    def clean_stale(self) -> None:
        """Remove what dead processes left behind (never what a live one uses)."""

    def release(self, keep: frozenset[str]) -> None:
        """Free this process's own resources beyond ``keep``: its participant is never
        destroyed (formation_ros/spin.py) nor used again."""


@dataclass(frozen=True)
class Unconfigured:
    """An RMW formation has no module for: its own defaults, nothing written or cleaned."""

    rmw: str
    configuration_envs: tuple[str, ...] = ()

    def configure(self, participants: int, discovery_range: str, run_dir: Path, env: dict[str, str],
                  heartbeat: float | None = None) -> tuple[Path | None, str]:
        """Nothing to write; a warning for a Fast DDS setting asked for."""
        warning = (f'--heartbeat {heartbeat:g} is a Fast DDS setting: {self.rmw} keeps its own re-send '
                   'timing') if heartbeat is not None else ''
        return None, warning

    def as_visitor(self) -> AbstractContextManager[None]:
        """Nothing to change."""
        return contextlib.nullcontext()

    def held(self) -> frozenset[str]:
        """Nothing tracked."""
        return frozenset()

    def clean_stale(self) -> None:
        """Nothing known to clean."""
        return None

    def release(self, keep: frozenset[str]) -> None:
        """Nothing known to release."""
        return None


TRANSPORTS = {DEFAULT_RMW: 'formation_tools.transport.fastdds:FastDDS'}
"""RMW implementation -> the module and class of its transport (imported when used: the
package itself stays light, and a transport module may use the package's modules)"""
CONFIGURATION_ENVS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
"""every known transport's configuration variables (the ros2 daemon's view depends on them;
tests/test_fastdds.py checks that each transport's are among them)"""


def current(env: Mapping[str, str] | None = None) -> Transport:
    """The transport of ``env``'s (default: this process's) RMW_IMPLEMENTATION."""
    rmw = (os.environ if env is None else env).get(RMW_ENV) or DEFAULT_RMW
    where = TRANSPORTS.get(rmw)
    if where is None:
        return Unconfigured(rmw)
    module, _, name = where.partition(':')
    made: Transport = getattr(importlib.import_module(module), name)()
    return made
