"""Fast DDS shared-memory files of dead processes: find them and remove them.

Every Fast DDS participant on a host keeps a segment ``/dev/shm/fastrtps_<16 chars>``
with a lock file ``..._el`` that it holds locked for its whole life, and listening
ports ``fastrtps_port<N>`` with ``..._el``/``..._sl`` lock files and a semaphore
``sem.fastrtps_port<N>_mutex``. A process that ends without destroying its participant
(SIGKILL, or formation's nodes, which exit without teardown: see
:mod:`formation_ros.spin`) leaves its files behind with their locks released. A lock
file that can be locked exclusively therefore belongs to a dead owner; the same rule
as Fast DDS's own ``fastdds shm clean``, done here because that tool is not in the pip
wheels. Lock files younger than ``min_age`` are left alone: a participant that is being
created may not hold its lock yet.
"""

from __future__ import annotations

import fcntl
import os
import re
import time
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

SHM_DIR = Path('/dev/shm')
SEGMENT_LOCK = re.compile(r'^fastrtps_[0-9a-z]{16}_(el|sl)$')
PORT_LOCK = re.compile(r'^fastrtps_port\d{1,5}_(el|sl)$')
PORT_SEGMENT = re.compile(r'^fastrtps_port\d{1,5}$')
MIN_AGE = 2.0
"""[s] lock files younger than this are never touched"""


@dataclass(frozen=True)
class Cleaned:
    """What :func:`clean_dead` removed and what it left because it is in use."""

    segments: int
    ports: int
    in_use: int
    files: tuple[str, ...]


def _unlocked(path: Path) -> bool:
    """True when nobody holds a lock on ``path`` (its owner is dead)."""
    try:
        with open(path, 'rb') as handle:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(handle, fcntl.LOCK_UN)
        return True
    except OSError:
        return False


def clean_dead(shm_dir: Path = SHM_DIR, min_age: float = MIN_AGE,
               only: Collection[str] | None = None) -> Cleaned:
    """Remove the segments and ports of dead participants under ``shm_dir``; ``only``: of
    these lock files alone (a test cleaning after its own participant, never the files of
    a flight starting beside it, which ``min_age`` protects otherwise)."""
    try:
        names = sorted(os.listdir(shm_dir))
    except OSError:
        return Cleaned(0, 0, 0, ())
    now = time.time()
    removed: list[str] = []
    segments = ports = in_use = 0
    for name in names:
        is_segment, is_port = SEGMENT_LOCK.match(name), PORT_LOCK.match(name)
        if not (is_segment or is_port) or (only is not None and name not in only):
            continue
        lock = shm_dir / name
        try:
            young = now - lock.stat().st_mtime < min_age
        except OSError:
            continue
        if young or not _unlocked(lock):
            in_use += 1
            continue
        _remove(shm_dir, name, bool(is_port), removed)
        if is_segment:
            segments += 1
        else:
            ports += 1
    # A port segment with no lock file has no listener: its owner closed it (or was cleaned
    # above) while a writer that died without teardown still counted as a user, so Fast DDS
    # never removed it. Our reading of Fast DDS: the next participant with that port id may
    # reuse it while peers write into it unread; a 40-process test's member once heard every
    # endpoint but no node name (once in 4 make test runs), with 80 such segments present.
    listed = set(names) - set(removed)
    for name in sorted(listed):
        if not PORT_SEGMENT.match(name) or f'{name}_el' in listed or f'{name}_sl' in listed:
            continue
        try:
            if now - (shm_dir / name).stat().st_mtime < min_age:
                continue
        except OSError:
            continue
        if _unlink([shm_dir / name], removed):
            _unlink([shm_dir / f'sem.{name}_mutex'], removed)
            ports += 1
    return Cleaned(segments, ports, in_use, tuple(removed))


def held_locks(shm_dir: Path = SHM_DIR, fd_dir: Path = Path('/proc/self/fd')) -> frozenset[str]:
    """The exclusive lock files (``..._el``) of segments and ports this process holds open:
    those of its own participants' segments and listening ports."""
    held = set()
    for fd in os.listdir(fd_dir):
        try:
            target = Path(os.readlink(fd_dir / fd))
        except OSError:
            continue  # closed meanwhile (the listing's own descriptor)
        if target.parent == shm_dir and target.name.endswith('_el') and (
                SEGMENT_LOCK.match(target.name) or PORT_LOCK.match(target.name)):
            held.add(target.name)
    return frozenset(held)


def release_own(keep: frozenset[str] = frozenset(), shm_dir: Path = SHM_DIR,
                fd_dir: Path = Path('/proc/self/fd')) -> Cleaned:
    """Remove this process's own segments and listening ports (:func:`held_locks`) but those
    of ``keep``, for participants that end without being destroyed and use DDS no more, so
    that no later :func:`clean_dead` has to find them (``formation fly``'s observer outlives
    its flight's last clean; ``keep``: what the process held before it). Ports opened shared
    (``_sl``) may be other live processes' too: they are left."""
    removed: list[str] = []
    held = held_locks(shm_dir, fd_dir) - keep
    ports = sum(bool(PORT_LOCK.match(name)) for name in held)
    for name in sorted(held):
        _remove(shm_dir, name, bool(PORT_LOCK.match(name)), removed)
    return Cleaned(len(held) - ports, ports, 0, tuple(removed))


def _remove(shm_dir: Path, lock: str, is_port: bool, removed: list[str]) -> None:
    """Remove the segment or port of lock file ``lock``: the lock, the segment and (a port)
    its semaphore."""
    base = lock[:-3]
    _unlink([shm_dir / lock, shm_dir / base] + ([shm_dir / f'sem.{base}_mutex'] if is_port else []),
            removed)


def _unlink(paths: list[Path], removed: list[str]) -> bool:
    """Remove each of ``paths`` that exists and can be removed, naming it in ``removed``;
    whether all of them are gone now."""
    gone = True
    for path in paths:
        try:
            path.unlink()
            removed.append(path.name)
        except FileNotFoundError:
            pass
        except OSError:
            gone = False
    return gone
