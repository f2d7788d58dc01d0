"""Property tests: random trees, positions and teams, each robot its own process over real ZeroMQ.

Every run must complete and its merged timeline must pass every check of analysis/timeline.py:
THEN order on the team timeline, every AND leaf exactly once, one OR child subtree, no behaviour twice,
no robot running two behaviours at once.
"""

import random
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from multi_robot_task_tree.experiment import run_kinematic
from multi_robot_task_tree.instances import random_case, write_case

pytestmark = pytest.mark.slow  # robot processes


@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck), derandomize=False)
@given(seed=st.integers(0, 2**32 - 1), n_robots=st.integers(2, 4))
def test_random_team_runs_complete_without_violations(seed, n_robots):
    rng = random.Random(seed)
    case = random_case(rng, n_robots)
    tree = case["task"]
    with tempfile.TemporaryDirectory() as tmp:
        task_file, scenario_file = write_case(case, Path(tmp))
        run = run_kinematic(task_file, scenario_file, real_time_factor=25.0, loop_hz=50.0, timeout=60.0)
    assert run["completed"], f"incomplete run for seed {seed}: {run}"
    assert run["violations"] == [], f"seed {seed}, tree {tree}: {run['violations']}"
    ran = [e["behavior"] for e in run["executions"]]
    assert len(ran) == len(set(ran)), f"a behaviour ran twice: {ran}"
