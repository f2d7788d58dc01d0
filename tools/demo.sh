#!/usr/bin/env bash
# `make demo`: two simulated robots (pybullet, headless) share the tea-time task on scenario tea_time_1:
# roslaunch on a master of its own, one task-tree node per robot (peers over CURVE-authenticated
# ZeroMQ, keys made for the run), PickAndPlace over actionlib, and the PR2 finding objects with its head
# camera (vision). Prints the execution table; the run goes to runs/ as JSON and as a bag of the same
# name (analyse it with: ./rosenv rosrun multi_robot_task_tree analyze_bag runs/<name>.bag).
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p runs
stamp="$(date +%Y%m%d_%H%M%S)"
status=0
rosrun multi_robot_task_tree run_experiment --sim pybullet --vision \
  --task config/tasks/tea_time.yaml --scenario config/scenarios/tea_time_1.yaml \
  --real-time-factor 5 --loop-hz 50 --json "runs/${stamp}_tea_time_tea_time_1.json" || status=$?
echo "[demo] $SECONDS s of wall time, exit status $status"
exit "$status"
