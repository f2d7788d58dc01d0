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
took() { printf '%d s' $(( SECONDS - $1 )); }

# The Debian packages: tools/debian-packages.txt (names, comments after '#').
mapfile -t APT_PACKAGES < <(sed 's/#.*//' "$ROOT/tools/debian-packages.txt" | tr -s ' \t' '\n\n' | grep -v '^$')
# With ROS Noetic already under /opt/ros/noetic, only the non-ROS tools come from apt.
NOETIC=/opt/ros/noetic/setup.bash
if [ -f "$NOETIC" ]; then
  APT_PACKAGES=(python3 python3-venv python3-dev python3-pip build-essential cmake graphviz xvfb iproute2 procps)
fi

# apt-get's output (with -o APT::Status-Fd=1) to a log, and one line per phase with a mark every 10 %.
# (Not with -o Dpkg::Use-Pty=0: together with Status-Fd=1 that leaves dpkg's maintainer scripts an
# unwritable stdout, and fontconfig's fails with 'printf: I/O error'.)
# It must never stop reading (dpkg's scripts would then write into a closed pipe and fail), so it
# runs without errexit/nounset, and takes the percentage only from a field that is one.
apt_progress() {
  set +eu
  local logfile=$1 phase="" shown=-1 line kind step
  while IFS= read -r line; do
    printf '%s\n' "$line" >>"$logfile"
    case $line in
      dlstatus:*) kind="downloading" ;;
      pmstatus:*) kind="unpacking and configuring" ;;
      *) continue ;;
    esac
    # dlstatus:N:PERCENT:text, pmstatus:PACKAGE[:ARCH]:PERCENT:text (N is a count, PERCENT has a point)
    [[ $line =~ :([0-9]+)\.[0-9]+: ]] || continue  # apt writes the percentage as %.4f
    step=$(( BASH_REMATCH[1] / 10 * 10 ))
    if [ "$kind" != "$phase" ]; then
      [ -n "$phase" ] && printf '\n'
      printf '[setup]     %s:' "$kind"
      phase=$kind shown=-1
    fi
    if [ "$step" -gt "$shown" ]; then printf ' %d%%' "$step"; shown=$step; fi
  done
  [ -n "$phase" ] && printf '\n'
  return 0
}

started=$SECONDS
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "[setup] error: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
    SUDO=sudo
  fi
  export DEBIAN_FRONTEND=noninteractive LANG=C LC_ALL=C
  log "1/3 Debian packages: ${#missing[@]} of tools/debian-packages.txt to install; reading the package lists"
  $SUDO apt-get update -qq >"$BUILD/apt.log" 2>&1 \
    || { tail -30 "$BUILD/apt.log" >&2; echo "[setup] error: apt-get update failed (log: $BUILD/apt.log)" >&2; exit 1; }
  # apt's own figures for what the install brings, dependencies included (the dry run answers 'no').
  plan=$($SUDO apt-get install --assume-no --no-install-recommends "${missing[@]}" 2>&1 || true)
  count=$(sed -n 's/.* \([0-9][0-9]*\) newly installed.*/\1/p' <<<"$plan")
  download=$(sed -n 's/^Need to get \([^ ]* [kMG]*B\).*/\1/p' <<<"$plan")
  disk=$(sed -n 's/^After this operation, \([^ ]* [kMG]*B\) of additional.*/\1/p' <<<"$plan")
  if [ "${count:-0}" -gt 0 ]; then
    log "    ${count} packages with their dependencies: ${download:-0 B} to download, ${disk:-?} on disk (apt's figures)"
  else
    log "    nothing new to fetch: configuring what an earlier install left unfinished"
  fi
  set +e
  $SUDO apt-get install -y -q --no-install-recommends -o APT::Status-Fd=1 "${missing[@]}" \
    2>>"$BUILD/apt.log" | apt_progress "$BUILD/apt.log"
  status=${PIPESTATUS[0]}
  set -e
  [ "$status" -eq 0 ] \
    || { tail -30 "$BUILD/apt.log" >&2; echo "[setup] error: apt-get install failed (log: $BUILD/apt.log)" >&2; exit 1; }
  log "    done in $(took "$started")"
else
  log "1/3 Debian packages present"
fi

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

# --- venv -----------------------------------------------------------------------------------
started=$SECONDS
venv_hash="$(hash_of "$ROOT/requirements.txt")-$(/usr/bin/python3 -V 2>&1)"
if [ "$(cat "$VENV/.stamp" 2>/dev/null)" != "$venv_hash" ]; then
  pinned=$(grep -cE '^[A-Za-z]' "$ROOT/requirements.txt")
  log "2/3 Python packages: the $pinned pinned in requirements.txt and their dependencies from PyPI into $VENV"
  log "    (about 920 MB installed, most of it opencv, scipy, scikit-learn, pybullet and matplotlib)"
  [ -x "$VENV/bin/python" ] || /usr/bin/python3 -m venv --system-site-packages "$VENV"
  # One dot per package pip collects, so a slow download still shows it is moving.
  printf '[setup]     collecting:'
  set +e
  "$VENV/bin/python" -m pip install --disable-pip-version-check --progress-bar off -r "$ROOT/requirements.txt" \
    2>&1 | tee "$BUILD/pip.log" | while IFS= read -r line; do [[ $line == Collecting* ]] && printf '.'; done
  status=${PIPESTATUS[0]}
  set -e
  printf '\n'
  [ "$status" -eq 0 ] \
    || { tail -30 "$BUILD/pip.log" >&2; echo "[setup] error: pip install failed (log: $BUILD/pip.log)" >&2; exit 1; }
  echo "$venv_hash" >"$VENV/.stamp"
  log "    done in $(took "$started"): $(du -sm "$VENV" | cut -f1) MB in $VENV"
else
  log "2/3 venv up to date"
fi

# --- catkin workspace ---------------------------------------------------------------------
ws_inputs=("$ROOT/package.xml" "$ROOT/CMakeLists.txt" "$ROOT/setup.py")
while IFS= read -r f; do ws_inputs+=("$f"); done < <(find "$ROOT/msg" "$ROOT/srv" "$ROOT/action" -type f | sort)
ws_hash="$(hash_of "${ws_inputs[@]}")$(printf '%s\n' "${ws_inputs[@]}" "$SRC_SPACE" | sha256sum | cut -c1-16)"
if [ "$(cat "$WS/.stamp" 2>/dev/null)" != "$ws_hash" ] || [ ! -e "$SRC_SPACE/multi_robot_task_tree/package.xml" ]; then
  started=$SECONDS
  log "3/3 catkin workspace $WS: generating the messages (source space $SRC_SPACE)"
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
  log "    done in $(took "$started")"
else
  log "3/3 catkin workspace up to date"
fi
log "ready: ./rosenv CMD... runs a command in this environment"
