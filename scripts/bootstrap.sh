#!/usr/bin/env bash
# Idempotent set-up of a bare machine: .venv from pinned requirements, the venv made a
# colcon underlay, colcon build of ros2_ws, and the formation (and, where no real ros2cli
# exists, ros2) commands in .venv/bin. A second run with nothing changed takes seconds.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
ws="$root/ros2_ws"
logdir="$root/.bootstrap-logs"
mkdir -p "$logdir"

step_name=""
step() { step_name="$1"; echo "[bootstrap] $1" >&2; }
# progress of a long, quiet step: run "$@" with its output in LOG and, every 15 s, say how
# long it has run and how many lines of LOG match PATTERN (packages done), then WHAT
with_progress() {
  local log="$1" pattern="$2" what="$3"; shift 3
  local started=$SECONDS status=0
  "$@" > "$log" 2>&1 &
  local pid=$!
  # tail --pid returns as soon as the step ends, or after 15 s
  while ! timeout 15 tail --pid="$pid" -f /dev/null; do
    local phase=""
    grep -q '^Installing collected packages' "$log" 2>/dev/null && phase=", installing them"
    echo "[bootstrap]   $(( SECONDS - started )) s: $(grep -c -E "$pattern" "$log" 2>/dev/null || true) $what$phase" >&2
  done
  wait "$pid" || status=$?
  echo "[bootstrap]   done in $(( SECONDS - started )) s" >&2
  return "$status"
}
fail() {
  echo "[bootstrap] FAILED at step '$step_name': $1" >&2
  [ -n "${2:-}" ] && { echo "[bootstrap] last lines of $2:" >&2; tail -n 25 "$2" >&2; }
  exit 1
}

step "python: checking for Python >= 3.11"
python_bin="${PYTHON:-python3}"
command -v "$python_bin" >/dev/null || fail "no $python_bin on PATH (install python3 >= 3.11)"
"$python_bin" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
  || fail "$("$python_bin" --version 2>&1) is too old: formation needs Python >= 3.11"
"$python_bin" -c 'import venv, ensurepip' 2>/dev/null \
  || fail "$python_bin has no venv/ensurepip module (on Debian: apt-get install python3-venv)"
command -v cmake >/dev/null || fail "cmake is missing (apt-get install cmake g++)"
command -v g++ >/dev/null || fail "a C++ compiler is missing (apt-get install g++)"

# The packet-loss tests drop packets between network namespaces with nftables; they need
# root, and without nft they are skipped, so a root set-up with apt installs it (pinned).
nftables_deb="nftables=1.0.6-2+deb12u2"
install_nftables() {
  apt-get install -y -q --no-install-recommends "$nftables_deb" >> "$logdir/apt.log" 2>&1
}
if ! command -v nft >/dev/null && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  step "apt: installing $nftables_deb (tests/test_hosts.py drops packets with nft)"
  : > "$logdir/apt.log"
  # a machine with no package lists yet needs an update first
  install_nftables || { apt-get update -q >> "$logdir/apt.log" 2>&1; install_nftables; } \
    || echo "[bootstrap] could not install $nftables_deb (see $logdir/apt.log):" \
            "the packet-loss tests will be skipped" >&2
fi

req_hash="$(sha256sum "$root/requirements.txt" | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$venv/.requirements.sha256" 2>/dev/null)" != "$req_hash" ]; then
  pinned="$(grep -c -E '^[A-Za-z0-9]' "$root/requirements.txt")"
  step "venv: installing $pinned pinned requirements into .venv (first run: minutes, mostly downloads)"
  [ -x "$venv/bin/python" ] || "$python_bin" -m venv "$venv" > "$logdir/venv.log" 2>&1 \
    || fail "could not create the venv" "$logdir/venv.log"
  with_progress "$logdir/pip.log" '^Collecting ' 'distributions collected (the pins and what they need)' \
    "$venv/bin/python" -m pip install --disable-pip-version-check --progress-bar off \
      -r "$root/requirements.txt" || fail "pip install -r requirements.txt failed" "$logdir/pip.log"
  rm -f "$venv/.cmake-patched"
  echo "$req_hash" > "$venv/.requirements.sha256"
else
  step "venv: up to date"
fi

# the example law package (examples/laws, docs/laws.md), editable: as a user installs their own
if ! "$venv/bin/python" -c 'import formation_example_laws' 2>/dev/null; then
  step "venv: installing the example law package examples/laws (editable)"
  "$venv/bin/python" -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation \
    -e "$root/examples/laws" > "$logdir/example-laws.log" 2>&1 \
    || fail "could not install examples/laws" "$logdir/example-laws.log"
fi

if [ ! -f "$venv/.cmake-patched" ]; then
  step "venv: pointing the wheels' CMake exports at this venv's Python and numpy headers"
  py_inc="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
  np_inc="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
  # grep exits 1 when nothing is left to rewrite (an earlier run did it): that is fine
  { grep -rlZ --include='*.cmake' '/opt/python/cp311-cp311' "$venv/share" 2>/dev/null || true; } \
    | xargs -0 -r sed -i \
        -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_inc#g" \
        -e "s#/opt/python/cp311-cp311/include/python3.11#$py_inc#g" \
    || fail "could not rewrite the CMake export files"
  touch "$venv/.cmake-patched"
fi

# The venv as an underlay, the way /opt/ros/jazzy is one: colcon's setup.bash chains it.
for shell_ext in sh bash; do
  cat > "$venv/local_setup.$shell_ext" <<EOF
# generated by scripts/bootstrap.sh: the formation venv as an ament/colcon underlay
_formation_venv="$venv"
case ":\${AMENT_PREFIX_PATH:-}:" in *":\$_formation_venv:"*) ;; *) export AMENT_PREFIX_PATH="\$_formation_venv\${AMENT_PREFIX_PATH:+:\$AMENT_PREFIX_PATH}";; esac
case ":\${CMAKE_PREFIX_PATH:-}:" in *":\$_formation_venv:"*) ;; *) export CMAKE_PREFIX_PATH="\$_formation_venv\${CMAKE_PREFIX_PATH:+:\$CMAKE_PREFIX_PATH}";; esac
case ":\${PATH}:" in *":\$_formation_venv/bin:"*) ;; *) export PATH="\$_formation_venv/bin:\$PATH";; esac
export RMW_IMPLEMENTATION="\${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
unset _formation_venv
EOF
done

stamp="$ws/install/.formation-build-stamp"
changed=""
if [ -f "$stamp" ]; then
  # Files only: Python and numba write caches into src/ through the symlink install (new
  # __pycache__ folders also touch their parent folder), which is not a change. Nor is a
  # module of a Python package (src/<pkg>/<pkg>/...): the install links the package's
  # folder, so an edited or new module is live at once; its setup.py, setup.cfg and
  # package.xml, and every interface file, still rebuild.
  changed="$(find "$root/src" "$ws/colcon_defaults.yaml" -name __pycache__ -prune \
             -o -type f -path "$root/src/*/*/*.py" -prune \
             -o -type f -newer "$stamp" -print -quit 2>/dev/null)"
fi
if [ ! -f "$stamp" ] || [ -n "$changed" ]; then
  step "colcon: building ros2_ws (packages in src/; first run: a few minutes, the interfaces' C++)"
  (
    cd "$ws"
    # shellcheck disable=SC1091
    . "$venv/local_setup.bash"
    # standard interfaces formation vendors (src/vendor/) are built only where no other
    # prefix provides them: a real ROS 2 install is never shadowed
    skip=()
    for vendored in "$root"/src/vendor/*/; do
      name="$(basename "$vendored")"
      IFS=: read -r -a prefixes <<< "${AMENT_PREFIX_PATH:-}"
      for prefix in "${prefixes[@]}"; do
        case "$prefix" in "$ws"/*) continue;; esac
        if [ -e "$prefix/share/ament_index/resource_index/packages/$name" ]; then
          skip+=("$name"); break
        fi
      done
    done
    packages="$(find "$root/src" -name package.xml | wc -l)"
    with_progress "$logdir/colcon.log" '^Finished <<<' "of $(( packages - ${#skip[@]} )) packages built" \
      "$venv/bin/colcon" build ${skip[@]:+--packages-skip "${skip[@]}"}
  ) || fail "colcon build failed (full log: $logdir/colcon.log and ros2_ws/log/latest_build)" \
          "$logdir/colcon.log"
  touch "$stamp"
else
  step "colcon: workspace up to date"
fi

step "commands: installing formation (and ros2 where no real ros2cli exists) into .venv/bin"
cat > "$venv/bin/formation" <<EOF
#!/usr/bin/env bash
# generated by scripts/bootstrap.sh: runs the formation CLI inside the built workspace
set -e
if [ -z "\${COLCON_PREFIX_PATH:-}" ] || [ "\${FORMATION_WS:-}" != "$ws" ]; then
  set +u
  . "$ws/install/setup.bash"
  export FORMATION_WS="$ws"
fi
exec "$venv/bin/python" -m formation_tools.cli "\$@"
EOF
chmod +x "$venv/bin/formation"
"$venv/bin/python" "$root/scripts/install_ros2_shim.py" "$venv" "$ws" \
  > "$logdir/ros2-shim.log" 2>&1 || fail "could not install the ros2 command" "$logdir/ros2-shim.log"
cat "$logdir/ros2-shim.log" >&2
echo "[bootstrap] ready: . ros2_ws/install/setup.bash gives the formation and ros2 commands" >&2
