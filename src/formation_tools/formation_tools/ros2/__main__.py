"""``python -m formation_tools.ros2``: the ``ros2`` command of the subset."""

from formation_tools.ros2.cli import entry

entry()
