#!/usr/bin/env bash
# One-shot, idempotent set-up of the dhc development environment:
#   1. the project virtual environment .venv (Python 3.10-3.13),
#   2. pinned pip dependencies (ROS 2 Jazzy wheels unless /opt/ros/jazzy is sourced),
#   3. planner_core and dhc_hardware installed editable,
#   4. colcon build of ros2_ws.
# Each step is skipped when its inputs have not changed since the last run (stamp files
# in .venv/), so a second call returns in about a second.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
log() { printf '[setup] %s\n' "$*" >&2; }

pick_python() {
  local c
  for c in "${PYTHON:-}" python3 python3.12 python3.11 python3.10 python3.13; do
    [ -n "$c" ] || continue
    command -v "$c" >/dev/null 2>&1 || continue
    if "$c" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)' 2>/dev/null; then
      echo "$c"; return 0
    fi
  done
  return 1
}

use_system_ros=0
if [ "${ROS_DISTRO:-}" = "jazzy" ] && [ -d /opt/ros/jazzy ]; then
  use_system_ros=1
fi

if [ ! -x .venv/bin/python ]; then
  py="$(pick_python)" || { echo "error: need Python 3.10-3.13 (set PYTHON=...)" >&2; exit 1; }
  log "creating .venv with $("$py" --version 2>&1)"
  if [ "$use_system_ros" = 1 ]; then
    "$py" -m venv --system-site-packages .venv
  else
    "$py" -m venv .venv
  fi
fi
# shellcheck disable=SC1091
. .venv/bin/activate

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

# --- pip dependencies ---------------------------------------------------------------
req_files=(scripts/setup.sh requirements/python.txt requirements/constraints.txt planner_core/pyproject.toml hardware/pyproject.toml)
[ "$use_system_ros" = 1 ] || req_files+=(requirements/ros.txt)
want="$(hash_of "${req_files[@]}")-sysros$use_system_ros"
if [ "$(cat .venv/.dhc-pip-stamp 2>/dev/null)" != "$want" ]; then
  log "installing pinned Python dependencies"
  python -m pip install -q --disable-pip-version-check 'pip>=23.2'
  reqs=(-r requirements/python.txt)
  [ "$use_system_ros" = 1 ] || reqs+=(-r requirements/ros.txt)
  python -m pip install -q --disable-pip-version-check -c requirements/constraints.txt "${reqs[@]}"
  # compat mode puts the src dirs on sys.path (a .pth file): the repository's planner_core/
  # directory must not shadow the package as a namespace package when cwd is on sys.path.
  python -m pip install -q --disable-pip-version-check --no-deps --config-settings editable_mode=compat \
    -e planner_core -e hardware
  echo "$want" > .venv/.dhc-pip-stamp
else
  log "Python dependencies up to date"
fi

# --- colcon build of ros2_ws ---------------------------------------------------------
if [ "$use_system_ros" = 0 ]; then
  export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
fi
src_hash="$(cd ros2_ws/src && find . -type f -not -name '*.pyc' -not -path '*/__pycache__/*' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)-sysros$use_system_ros"
if [ "$(cat .venv/.dhc-colcon-stamp 2>/dev/null)" != "$src_hash" ] || [ ! -f ros2_ws/install/setup.sh ]; then
  log "colcon build of ros2_ws"
  # A released irobot_create_msgs or tf2_msgs in the underlay (full ROS install) wins over
  # our subset of it (ros2_ws/src/<pkg>/README.md): do not build ours over it.
  skipped=()
  for pkg in irobot_create_msgs tf2_msgs; do
    if prefix="$(scripts/underlay_package_prefix.sh "$pkg")"; then
      log "using the released $pkg in $prefix (ours is skipped)"
      skipped+=("$pkg")
      rm -rf "ros2_ws/install/$pkg" "ros2_ws/build/$pkg"   # an earlier build of ours
    fi
  done
  skip=()
  [ "${#skipped[@]}" = 0 ] || skip=(--packages-skip "${skipped[@]}")
  (cd ros2_ws && colcon --log-base log build "${skip[@]}" \
      --cmake-args -DBUILD_TESTING=OFF >build.log 2>&1) \
    || { tail -n 60 ros2_ws/build.log >&2; echo "error: colcon build failed (full log: ros2_ws/build.log)" >&2; exit 1; }
  echo "$src_hash" > .venv/.dhc-colcon-stamp
else
  log "ros2_ws up to date"
fi
log "ready"
