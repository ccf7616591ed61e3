"""The log's file names in a run directory: light (no MCAP reader, no numba), so that
``formation fly`` can name the file before a flight without importing the reader."""

RUN_LOG = 'run.mcap'
"""the log's name in a run directory (``formation fly`` and ``formation simulate`` write it)"""
UNFINISHED_SUFFIX = '.unfinished'
"""``formation recover`` keeps an unfinished log beside its recovered copy under this suffix
(not ``.mcap``: the recovered log is the run's log)"""
