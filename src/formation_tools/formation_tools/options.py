"""Choices the ``formation`` parser offers and the tools act on: one home, importable
without the tools' own dependencies (the parser must start fast: formation_tools.cli)."""

ON_NODE_EXIT = ('continue', 'abort')
"""what ``formation fly --on-node-exit`` may say about an agent or the leader node that
exits mid-flight, the default first: go on (its vehicle flies the failsafe) or stop the run"""
ABORT_ON_EXIT = ON_NODE_EXIT[1]
