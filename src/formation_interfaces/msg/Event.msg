# Something that happened in a run: a start, an end, a fault, a rejected input.
uint8 INFO=0
uint8 WARN=1
uint8 ERROR=2

# header.stamp: simulation time of the event; frame_id: world.
std_msgs/Header header

# INFO, WARN or ERROR.
uint8 level

# Node that reports it, e.g. /sim or /uav2/agent.
string source

# Short machine-readable kind, e.g. run_started, run_complete, command_rejected.
string kind

# Agent it concerns, empty when none.
string agent

# Human-readable details.
string detail
