"""Every exit code of formation's processes, named once.

Nodes (``ros2 run formation_* ...``) and the ``formation`` command share the small
numbers; the orchestrator reports a node's code by these names.
"""

OK = 0
"""success (a node stopped by SIGINT, SIGTERM or SIGHUP exits OK too, as rclpy's demos do)"""
FAILED = 1
"""a run or tool failed (the ``formation`` command); a node that hung at exit and was
ended by its watchdog (Python's faulthandler exits 1, its stacks in the log)"""
BAD_PARAMETERS = 2
"""a node's parameters, or the command's input (scenario, arguments, log), are invalid"""
RUN_ABORTED = 3
"""the simulator ended the run early: ``safety.on_crash: abort``"""
DISK_FULL = 4
"""the recorder stopped: the disk would not hold more (the file is finalized)"""
SAMPLES_LOST = 5
"""the recorder finished but some samples never reached it (counted per topic in the log)"""
VEHICLE_CRASHED = 6
"""``formation analyze`` (and ``fly`` / ``simulate``, which analyse their run): the run's log
holds a vehicle crash (its metrics say ``verdict: crashed``)"""
NO_FORMATION = 7
"""as VEHICLE_CRASHED, when no vehicle crashed but fewer than two flew the formation at the end
(the others lost to failsafe; metrics: ``verdict: no_formation``)"""
RUN_INTERRUPTED = 8
"""as VEHICLE_CRASHED, for a log that ends before its scenario's last tick (the run was
stopped or killed; metrics: ``verdict: interrupted``); RUN_ABORTED for ``verdict: aborted``"""
AGENTS_LOST = 9
"""as VEHICLE_CRASHED, for a run that flew to the end but lost agents to failsafe on the
way (metrics: ``verdict: degraded``)"""
OVERLOADED = 10
"""as VEHICLE_CRASHED, for a free-running run the machine did not keep up with (metrics:
``verdict: overloaded``)"""
INTERRUPTED = 130
"""the ``formation`` command was stopped by a signal (128 + SIGINT, as a shell reports it)"""

NODE_CODES = {OK: 'ok', FAILED: 'failed', BAD_PARAMETERS: 'bad parameters', RUN_ABORTED: 'run aborted',
              DISK_FULL: 'disk full', SAMPLES_LOST: 'samples lost'}
"""What a node's exit code means, for the orchestrator's report."""
