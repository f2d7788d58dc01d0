#!/usr/bin/env bash
# One-command, idempotent set-up for a fresh Debian 12 machine (or one with /opt/ros/noetic):
#   1. ROS 1 and the build tools from Debian's packages (skipped when all are present);
#   2. a venv under build/venv (--system-site-packages, so ROS's Python stays visible) with the
#      pinned requirements.txt (skipped while requirements.txt is unchanged);
#   3. an out-of-tree catkin workspace under build/ws whose src/ links to this repository, built
#      with catkin_make (skipped while the package, messages and setup.py are unchanged).
# Each step records a stamp holding the hash of its inputs, so a second run costs a few seconds.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="$ROOT/build"
VENV="$BUILD/venv"
WS="$BUILD/ws"
# The workspace's source space is a link to this repository. It must live outside the repository:
# a link inside it that points back at it is a loop for the `find -L` that rosrun runs.
SRC_SPACE="${XDG_CACHE_HOME:-$HOME/.cache}/multi_robot_task_tree/src-$(printf '%s' "$ROOT" | sha256sum | cut -c1-12)"
mkdir -p "$BUILD"
# Debian's /usr/bin first: the pyenv python3 on some machines cannot see ROS.
export PATH="/usr/bin:/bin:/usr/sbin:/sbin:$PATH"

log() { printf '[setup] %s\n' "$*"; }

APT_PACKAGES=(
  python3 python3-venv python3-dev python3-pip python3-yaml python3-catkin-pkg
  build-essential cmake
  ros-core catkin python3-rospy python3-actionlib python3-rostest python3-rosbag
  ros-message-generation ros-message-runtime
  libstd-msgs-dev python3-std-msgs libgeometry-msgs-dev python3-geometry-msgs
  libsensor-msgs-dev python3-sensor-msgs libactionlib-msgs-dev python3-actionlib-msgs
  ros-std-msgs ros-geometry-msgs ros-sensor-msgs ros-actionlib-msgs ros-rosgraph-msgs
  libros-rosgraph-msgs-dev python3-rosgraph-msgs librosbag-dev python3-actionlib-tools
  rosbash graphviz ros-robot-state-publisher python3-tf2-ros python3-tf2-msgs python3-tf2-geometry-msgs
  python3-visualization-msgs rviz xvfb
  iproute2 procps
)
# With ROS Noetic already under /opt/ros/noetic, only the non-ROS tools come from apt.
NOETIC=/opt/ros/noetic/setup.bash
if [ -f "$NOETIC" ]; then
  APT_PACKAGES=(python3 python3-venv python3-dev python3-pip build-essential cmake iproute2 procps)
fi

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing ${#missing[@]} Debian packages: ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "[setup] error: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
    SUDO=sudo
  fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >"$BUILD/apt.log" 2>&1 \
    || { tail -30 "$BUILD/apt.log" >&2; echo "[setup] error: apt-get install failed (log: $BUILD/apt.log)" >&2; exit 1; }
else
  log "Debian packages present"
fi

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

# --- venv -----------------------------------------------------------------------------------
venv_hash="$(hash_of "$ROOT/requirements.txt")-$(/usr/bin/python3 -V 2>&1)"
if [ "$(cat "$VENV/.stamp" 2>/dev/null)" != "$venv_hash" ]; then
  log "creating venv $VENV"
  [ -x "$VENV/bin/python" ] || /usr/bin/python3 -m venv --system-site-packages "$VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$ROOT/requirements.txt" >"$BUILD/pip.log" 2>&1 \
    || { tail -30 "$BUILD/pip.log" >&2; echo "[setup] error: pip install failed (log: $BUILD/pip.log)" >&2; exit 1; }
  echo "$venv_hash" >"$VENV/.stamp"
else
  log "venv up to date"
fi

# --- catkin workspace ---------------------------------------------------------------------
ws_inputs=("$ROOT/package.xml" "$ROOT/CMakeLists.txt" "$ROOT/setup.py")
while IFS= read -r f; do ws_inputs+=("$f"); done < <(find "$ROOT/msg" "$ROOT/srv" "$ROOT/action" -type f | sort)
ws_hash="$(hash_of "${ws_inputs[@]}")$(printf '%s\n' "${ws_inputs[@]}" "$SRC_SPACE" | sha256sum | cut -c1-16)"
if [ "$(cat "$WS/.stamp" 2>/dev/null)" != "$ws_hash" ] || [ ! -e "$SRC_SPACE/multi_robot_task_tree/package.xml" ]; then
  log "building catkin workspace $WS (source space $SRC_SPACE)"
  mkdir -p "$WS" "$SRC_SPACE"
  ln -sfn "$ROOT" "$SRC_SPACE/multi_robot_task_tree"
  # catkin must not look for packages inside our own build tree.
  touch "$BUILD/CATKIN_IGNORE"
  (
    # shellcheck disable=SC1090
    if [ -f "$NOETIC" ]; then source "$NOETIC"; fi
    cd "$WS"
    catkin_make --source "$SRC_SPACE" -DPYTHON_EXECUTABLE=/usr/bin/python3 -DCATKIN_ENABLE_TESTING=OFF \
      >"$BUILD/catkin.log" 2>&1
  ) || { tail -40 "$BUILD/catkin.log" >&2; echo "[setup] error: catkin_make failed (log: $BUILD/catkin.log)" >&2; exit 1; }
  echo "$ws_hash" >"$WS/.stamp"
else
  log "catkin workspace up to date"
fi
log "ready: ./rosenv CMD... runs a command in this environment"
