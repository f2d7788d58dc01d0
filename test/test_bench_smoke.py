"""Smoke run of every benchmark at tiny sizes (real robot processes over ZeroMQ), and the arithmetic they rest on.

``bench/run_all --quick`` runs each benchmark once with the smallest sizes; the test checks that each wrote
its JSON with the stamp (machine, date, commit) and the figures the docs quote, that the figures are
plausible (runs complete, the paper's scheme sends more, no heuristic beats the optimum), and that the
summary and the scale plot exist. The optimum's branch and bound is checked against brute force, its
duration model against the kinematic world's motions, and the decision-latency arithmetic against a
hand-made timeline.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.cases import random_instance, tea_time_case  # noqa: E402
from bench.latency import decision_latencies  # noqa: E402
from bench.schedule import Model, allowed, auction, greedy, optimum, replay  # noqa: E402
from multi_robot_task_tree.tree.loader import parse_task  # noqa: E402

STAMP_KEYS = {"benchmark", "machine", "date", "commit", "dirty", "command", "params", "results"}


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run([sys.executable, "-m", "bench.run_all", "--quick", "--quiet", "--out-dir", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def load(out: Path, name: str) -> dict:
    doc = json.loads((out / f"{name}.json").read_text())
    assert STAMP_KEYS <= set(doc), f"{name}: missing {STAMP_KEYS - set(doc)}"
    assert doc["benchmark"] == name
    assert doc["machine"]["nproc"] >= 1 and doc["machine"]["cpu_model"]
    assert len(doc["machine"]["loadavg"]) == 3
    assert len(doc["commit"]) == 40 or doc["commit"] == "unknown"
    return doc


@pytest.mark.slow
def test_loop_cost_json(quick_results):
    doc = load(quick_results, "loop_cost")
    (row,) = doc["results"]
    assert row["tree"] == "tea_time" and row["nodes"] == 12 and row["robots"] == 2
    assert 0 < row["rate_hz_mean"] <= row["target_hz"] * 1.1
    assert 0 < row["cpu_share_mean"] < 1.0 and row["rss_mb_mean"] > 5
    assert row["step_cpu_ms_mean"] > 0 and not row["violations"]
    assert set(row["per_robot"]) == {"pr2", "baxter"}
    assert doc["profile"]["by_own_time"], "the profile lists no functions"
    assert "| tree" in doc["table_md"]


@pytest.mark.slow
def test_decision_latency_json(quick_results):
    doc = load(quick_results, "decision_latency")
    (row,) = doc["results"]
    later = row["after_a_predecessor_or_previous_step"]
    assert later["n"] >= 2 and 0 <= later["median_ms"] <= later["p95_ms"]
    assert all(run["completed"] and not run["violations"] for run in doc["runs"])
    assert doc["published"]["mean_s"] == [0.40, 0.45]


@pytest.mark.slow
def test_traffic_json(quick_results):
    doc = load(quick_results, "traffic")
    (row,) = doc["results"]
    ours, paper = row["modes"]["changes"], row["modes"]["paper"]
    for mode in (ours, paper):
        assert mode["completed"] and not mode["violations"]
        assert mode["run"]["bytes_sent_per_s"] > 0 and mode["idle"]["bytes_sent_per_s"] > 0
    assert paper["run"]["bytes_sent_per_s"] > ours["run"]["bytes_sent_per_s"]
    assert paper["run"]["by_type"].get("states", 0) > 0 and "states" not in ours["run"]["by_type"]
    assert row["bytes_ratio_run"] > 1 and isinstance(row["same_allocation"], bool)


@pytest.mark.slow
def test_allocation_json(quick_results):
    doc = load(quick_results, "allocation")
    summary = doc["results"]["summary"]
    assert summary["completed"] == summary["instances"] == 2
    for method in ("ours", "ours_net", "ours_replayed", "auction", "greedy", "greedy_or_aware"):
        assert summary[method]["mean_ratio"] >= 1 - 1e-9, f"{method} beat the optimum"
    for row in doc["results"]["instances"]:
        assert all(r >= 1 - 1e-9 for r in row["ratio"].values() if r is not None)
        for run in row["runs"].values():  # what the robots count, reservations among it
            assert set(run["claim_stats"]) >= {"claims", "reservations", "won", "closer"}
            assert run["claim_stats"]["reservations"] <= run["claim_stats"]["claims"]
    assert {(s["threshold"], s["falloff"]) for s in doc["results"]["sweep"]} == {(0.1, 0.02), (0.3, 0.02)}


@pytest.mark.slow
def test_scale_json_and_plot(quick_results):
    doc = load(quick_results, "scale")
    results = doc["results"]
    assert {p["robots"] for p in results["by_robots"]} == {2, 3}
    assert {p["leaves"] for p in results["by_leaves"]} == {10, 20}
    assert {p["mode"] for p in results["by_robots"]} == {"changes", "paper"}
    for key in ("changes:step_cpu_ms", "changes:bytes_sent_per_s", "paper:step_cpu_ms", "paper:bytes_sent_per_s"):
        assert not math.isnan(results["growth"]["robots"][key]["slope"])
    assert (quick_results / "scale.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_simulator_json(quick_results):
    doc = load(quick_results, "simulator")
    (row,) = [r for r in doc["results"]["rows"] if not r["vision"]]
    assert row["wall_s"] > 0 and row["makespan_s"] > 0 and row["completed"] == "1/1"
    assert {r["vision"] for r in doc["results"]["rows"]} == {False, True}


@pytest.mark.slow
def test_summary_table(quick_results):
    text = (quick_results / "summary.md").read_text()
    assert "| figure" in text and "decision latency" in text and "peer traffic" in text
    assert "allocation" in text and "scale" in text and "commit" in text and "simulator" in text


# --- the arithmetic, without processes -----------------------------------------------------------------
def brute_force(model: Model, tree) -> float:
    """Every dispatch order of every (step, robot), no pruning: tiny instances only."""
    best = math.inf

    def visit(done: set, taken: set, position: dict, free: dict, ends: dict, span: float) -> None:
        nonlocal best
        if tree.root.completed_by(done):
            best = min(best, span)
            return
        for leaf in tree.leaves:
            # allowed() needs its predecessors done: dispatch in time order is emulated with their ends.
            if not allowed(tree, leaf, set(ends), taken):
                continue
            ready = max([0.0] + [ends[x.id] for node in leaf.prerequisites() for x in node.leaves() if x.id in ends])
            for robot in model.robots:
                start = max(free[robot], ready)
                end = start + model.duration(robot, position[robot], leaf)
                visit(done | {leaf.id}, taken | {leaf.id}, {**position, robot: model.end_position(robot, leaf)},
                      {**free, robot: end}, {**ends, leaf.id: end}, max(span, end))

    visit(set(), set(), dict(model.robots), dict.fromkeys(model.robots, 0.0), {}, 0.0)
    return best


@pytest.mark.parametrize("seed", range(12))
def test_optimum_matches_brute_force(seed):
    case = random_instance(seed, 2 + seed % 2, max_leaves=4)
    tree, model = parse_task(case["task"]), Model.of_case(case)
    best, _ = optimum(model, tree)
    assert best.makespan == pytest.approx(brute_force(model, tree), abs=1e-6)
    for other in (auction(model, tree), greedy(model, tree), greedy(model, tree, or_aware=True)):
        assert other.makespan >= best.makespan - 1e-9
    # The optimum's own plan, replayed, gives the optimum again.
    steps = [{"robot": r, "behavior": label, "start": s, "end": e} for r, label, s, e in best.steps]
    assert replay(model, tree, steps).makespan == pytest.approx(best.makespan)


@pytest.mark.parametrize("seed", [*range(4), "tea_time"])
def test_the_schedule_model_times_a_step_as_the_kinematic_world_runs_it(seed, tmp_path):
    """The baselines' duration of a step is the team runs' motion: same robot, same gripper position
    (random instances: robots r0, r1, ... in straight lines; tea time: the calibrated pr2 and baxter)."""
    from bench.allocation import ROBOT_SPEED
    from multi_robot_task_tree.behaviours.kinematic_world import KinematicWorld
    from multi_robot_task_tree.behaviours.motion import MotionModel
    from multi_robot_task_tree.instances import write_case
    from multi_robot_task_tree.scenario import load_scenario

    case = tea_time_case() if seed == "tea_time" else random_instance(4000 + seed, 2 + seed % 3, max_leaves=6)
    tree, model = parse_task(case["task"]), Model.of_case(case, ROBOT_SPEED)
    scenario = load_scenario(write_case(case, tmp_path)[1])  # as run_kinematic reads the case
    leaves = tree.leaves
    clock = [0.0]

    def fresh_world() -> KinematicWorld:
        return KinematicWorld.in_memory(scenario, lambda: clock[0], MotionModel.load(robot_speed=ROBOT_SPEED))

    for robot in model.robots:
        for i, leaf in enumerate(leaves):
            # From home (where every motion parks the gripper) ...
            world, clock[0] = fresh_world(), 3.0
            plan = world.start_motion(robot, leaf.obj, scenario.objects[leaf.obj].place)
            assert plan.end - plan.start == pytest.approx(model.duration(robot, model.robots[robot], leaf), abs=1e-9)
            clock[0] = plan.end
            assert world.gripper_position(robot) == pytest.approx(model.end_position(robot, leaf), abs=1e-9)
            # ... and from wherever a motion of another object, cut short, left it.
            other = leaves[(i + 1) % len(leaves)]
            if other.obj == leaf.obj:
                continue
            world, clock[0] = fresh_world(), 0.0
            first = world.start_motion(robot, other.obj, scenario.objects[other.obj].place)
            clock[0] = first.start + (0.1 + 0.8 * i / len(leaves)) * (first.end - first.start)
            world.cancel_motion(robot)
            gripper = world.gripper_position(robot)
            assert gripper != model.robots[robot]
            plan = world.start_motion(robot, leaf.obj, scenario.objects[leaf.obj].place)
            assert plan.end - plan.start == pytest.approx(model.duration(robot, gripper, leaf), abs=1e-9)


def test_decision_latency_arithmetic():
    tree = parse_task({"name": "t", "root": {"THEN": ["PickAndPlace(A)", {"OR": ["PickAndPlace(B)", "PickAndPlace(C)"]},
                                                      "PickAndPlace(D)"]}})
    executions = [
        {"robot": "r0", "behavior": "PickAndPlace(A)", "start": 0.1, "end": 5.0},
        {"robot": "r1", "behavior": "PickAndPlace(C)", "start": 5.05, "end": 9.0},   # waited for A (by r0)
        {"robot": "r0", "behavior": "PickAndPlace(D)", "start": 9.2, "end": 12.0},   # waited for the OR (C)
    ]
    records = {r["behavior"]: r for r in decision_latencies(tree, executions)}
    assert records["PickAndPlace(A)"]["latency"] == pytest.approx(0.1)
    assert records["PickAndPlace(A)"]["waited_for"] == "run start"
    assert records["PickAndPlace(C)"]["latency"] == pytest.approx(0.05)
    assert records["PickAndPlace(D)"]["ready"] == pytest.approx(9.0)
    assert records["PickAndPlace(D)"]["latency"] == pytest.approx(0.2)
