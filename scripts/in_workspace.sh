#!/usr/bin/env bash
# Runs a command with the built workspace (and the venv underlay) sourced.
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$root/ros2_ws/install/setup.bash"
export PATH="$root/.venv/bin:$PATH"
cd "$root"
exec "$@"
