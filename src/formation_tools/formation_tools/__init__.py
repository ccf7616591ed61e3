"""The ``formation`` command and the tools above the nodes."""

__version__ = '0.1.0'
