"""Where the wanted messages are in a decompressed MCAP chunk: one walk over its records.

A chunk's records are a sequence of (opcode u8, length u64, body); a message body starts
with (channel u16, sequence u32, log time u64, publish time u64) and then its CDR data.
:func:`message_offsets` returns, for every message whose channel is wanted, one row
``(channel, data start, data length, doubles start, log time [ns])``: ``doubles start``
is where the doubles of a fixed-layout ROS message begin (after its 4-byte CDR
encapsulation, the header stamp and ``strings[channel]`` strings, 8-aligned).

The walk is sequential (each record's length says where the next one starts), so it
runs as machine code when numba is installed (a run of 500 vehicles holds millions of
records) and as Python otherwise; a test holds the two equal on a real log.
"""

from __future__ import annotations

import numpy as np

COLUMNS = 5
CHANNEL, DATA, LENGTH, DOUBLES, LOG_TIME = range(COLUMNS)
_OP_MESSAGE = 0x05


def _u16(b, at):
    return int(b[at]) | (int(b[at + 1]) << 8)


def _u32(b, at):
    return _u16(b, at) | (_u16(b, at + 2) << 16)


def _u64(b, at):
    return _u32(b, at) | (_u32(b, at + 4) << 32)


def _walk(records, strings, out):
    """Fill ``out (M, 5)`` with the rows of the wanted messages; returns how many."""
    end = records.shape[0]
    pos = 0
    count = 0
    n_channels = strings.shape[0]
    while pos + 9 <= end:
        opcode = records[pos]
        length = _u64(records, pos + 1)
        body = pos + 9
        if opcode == _OP_MESSAGE:
            channel = _u16(records, body)
            if channel < n_channels and strings[channel] >= 0:
                data = body + 22
                offset = 8  # after the stamp, relative to the end of the encapsulation
                for _ in range(strings[channel]):
                    offset = (offset + 4 + _u32(records, data + 4 + offset) + 3) & ~3
                out[count, 0] = channel
                out[count, 1] = data
                out[count, 2] = length - 22
                out[count, 3] = data + 4 + ((offset + 7) & ~7)
                out[count, 4] = _u64(records, body + 6)
                count += 1
        pos = body + length
    return count


try:
    from numba import njit
except ImportError:  # the same walk in Python
    _compiled = None
else:
    _u16 = njit(cache=True)(_u16)
    _u32 = njit(cache=True)(_u32)
    _u64 = njit(cache=True)(_u64)
    _compiled = njit(cache=True)(_walk)


def message_offsets(records: np.ndarray, strings: np.ndarray, compiled: bool | None = None) -> np.ndarray:
    """Rows (M, 5) int64 of the wanted messages of one chunk's ``records`` (uint8): see the
    module docstring. ``strings (C,)`` int64, by channel id: how many strings follow the
    stamp, or -1 for a channel not wanted (ids beyond C are not wanted either)."""
    # a message record is at least 9 + 22 bytes: a bound on how many there can be
    out = np.empty((records.shape[0] // 31 + 1, COLUMNS), dtype=np.int64)
    walk = _compiled if (compiled is None or compiled) and _compiled is not None else _walk
    if compiled and _compiled is None:
        raise ImportError('numba is not installed')
    return out[:walk(records, strings, out)]
