"""The update loop runs on the ROS clock: the same task at two real-time factors, the same run.

Real roslaunch, real pybullet, real bags. The task is run at 0.5 and at 4 times real time; the two bags
must show the same allocation (each robot the same steps in the same order) and the same activation
curves per simulated second.

Tolerance, and why: the robots' common start is agreed on the parameter server and the activation
spreads per loop period of simulated time (a loop that falls behind spreads the periods it missed), so
the curves are the same function of simulated time. What differs is wall latency multiplied by the
factor: a goal reaches the sim, and its result the robot, a few wall milliseconds late, which at 4x is
up to ~0.1 simulated second per step edge; and a teammate's 'done' is believed once the world shows
it, at the sim's next pose message (every 0.05 simulated second) and the robot's next cycle after it.
So for every state sample of one run, some sample of the other within 0.2 s (four loop periods at
20 Hz) must have a level within 15% of the node's peak level.
Measured on this 2-core machine: 7.2% at load 4; on fresh Debian roots 11.8% (load 4) and 12.2% (load
10-12), always at one step edge of the Baxter; without the common start, 35%, so the test fails. A
loop on the wall clock (the behaviour this test guards against) differs far more. Without the
catch-up (one spread per step: a loop that falls behind at 4x loses periods) it measured 12.2%, which
this tolerance no longer tells apart from the fresh roots' figures.
"""

from __future__ import annotations

import bisect
from pathlib import Path

import pytest

from multi_robot_task_tree.analysis.bag import read_bag
from multi_robot_task_tree.experiment import run_pybullet

ROOT = Path(__file__).resolve().parents[1]
FACTORS = (0.5, 4.0)
SHIFT_S = 0.2
LEVEL_TOLERANCE = 0.15


def curves(bag: str) -> dict[str, dict[str, tuple[list[float], list[float]]]]:
    run = read_bag(bag)
    return {robot: {node: (line.times, line.levels) for node, line in nodes.items()}
            for robot, nodes in run.timelines.items()}


def worst_gap(x: dict, y: dict) -> tuple[float, str]:
    """The largest level difference (share of the node's peak) from a sample of ``x`` to ``y``'s nearest
    level within ``SHIFT_S``, and where."""
    worst, where = 0.0, ""
    for robot, nodes in x.items():
        for node, (times, levels) in nodes.items():
            other_t, other_l = y[robot][node]
            peak = max(max(levels), max(other_l), 1e-9)
            for t, level in zip(times, levels, strict=True):
                lo, hi = bisect.bisect_left(other_t, t - SHIFT_S), bisect.bisect_right(other_t, t + SHIFT_S)
                if lo >= hi:
                    continue  # the other run has no sample near t (its loop stalled there)
                gap = min(abs(level - other_l[j]) for j in range(lo, hi)) / peak
                if gap > worst:
                    worst, where = gap, f"{robot} node {node} at {t:.2f} s"
    return worst, where


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_same_task_at_two_real_time_factors_is_the_same_run(tmp_path):
    runs, lines = {}, {}
    for factor in FACTORS:
        run = run_pybullet(str(ROOT / "config/tasks/and.yaml"), str(ROOT / "config/scenarios/simple_2.yaml"),
                           real_time_factor=factor, loop_hz=20.0, timeout=240.0, record=True,
                           bag=str(tmp_path / f"x{factor:g}.bag"))
        assert run["completed"] and run["violations"] == [], run
        runs[factor], lines[factor] = run, curves(run["bag"])

    def allocation(run: dict) -> dict[str, list[str]]:
        steps: dict[str, list[str]] = {}
        for e in sorted(run["executions"], key=lambda e: e["start"]):
            steps.setdefault(e["robot"], []).append(e["behavior"])
        return steps

    slow, fast = FACTORS
    assert allocation(runs[slow]) == allocation(runs[fast])
    for x, y in ((lines[slow], lines[fast]), (lines[fast], lines[slow])):
        gap, where = worst_gap(x, y)
        print(f"largest activation difference: {gap:.1%} of the peak ({where})")
        assert gap <= LEVEL_TOLERANCE, f"activation differs by {gap:.1%} of its peak ({where})"
    # The starts agree in simulated time, not only in order (the common start on the ROS clock).
    for a, b in zip(sorted(runs[slow]["executions"], key=lambda e: (e["robot"], e["start"])),
                    sorted(runs[fast]["executions"], key=lambda e: (e["robot"], e["start"])), strict=True):
        assert abs(a["start"] - b["start"]) < 0.5, (a, b)
