"""Where each step stands on the team, from the robots' tree states and events: what rviz's markers show."""

from __future__ import annotations

from types import SimpleNamespace

from multi_robot_task_tree.analysis.snapshot import TreeSnapshot, tree_from_nodes
from multi_robot_task_tree.analysis.step_states import StepEvent, StepState, step_states, task_summary

# THEN(PickAndPlace(Cup), OR(PickAndPlace(Tea), PickAndPlace(Sugar)))
NODES = [("0", "THEN 0", "THEN"), ("0.0", "PickAndPlace(Cup)", "BEHAVIOUR"), ("0.1", "OR 0.1", "OR"),
         ("0.1.0", "PickAndPlace(Tea)", "BEHAVIOUR"), ("0.1.1", "PickAndPlace(Sugar)", "BEHAVIOUR")]


UNSET = {"activation_level": 0.0, "activation_potential": 0.0, "active": False, "done": False,
         "peer_active": False, "peer_done": False, "owner": ""}


def snapshot(robot: str, running: str = "", **flags: dict) -> TreeSnapshot:
    """``flags``: "_" + node id with dots as underscores ("_0_1_0") -> NodeState fields (as a message has them)."""
    nodes = [SimpleNamespace(id=i, label=label, kind=kind, **{**UNSET, **flags.get("_" + i.replace(".", "_"), {})})
             for i, label, kind in NODES]
    return TreeSnapshot(robot, 1, 1.0, bool(running), running, 0.1, tree_from_nodes(nodes))


def test_a_fresh_tree_waits_everywhere():
    states = step_states({"pr2": snapshot("pr2"), "baxter": snapshot("baxter")})
    assert {s.state for s in states.values()} == {StepState.WAITING}
    assert states["0.0"].describe() == "Cup: waiting"


def test_running_held_and_done_name_the_robot():
    pr2 = snapshot("pr2", running="0.0", _0_0={"active": True, "owner": "pr2", "peer_active": True})
    baxter = snapshot("baxter", _0_0={"peer_active": True, "owner": "pr2"},
                      _0_1_0={"active": True, "owner": "baxter", "peer_active": True})
    states = step_states({"pr2": pr2, "baxter": baxter})
    assert (states["0.0"].state, states["0.0"].robot) == (StepState.RUNNING, "pr2")
    assert (states["0.1.0"].state, states["0.1.0"].robot) == (StepState.HELD, "baxter")
    assert states["0.1.0"].describe() == "Tea: held by baxter"
    done = snapshot("baxter", _0_0={"done": True, "peer_done": True, "owner": "pr2"})
    states = step_states({"pr2": snapshot("pr2"), "baxter": done})
    assert (states["0.0"].state, states["0.0"].robot) == (StepState.DONE, "pr2")
    assert task_summary(states) == "1 of 3 steps done"


def test_an_or_done_by_one_branch_leaves_the_other_not_needed():
    snap = snapshot("pr2", _0_1={"done": True}, _0_1_0={"done": True, "owner": "pr2"})
    states = step_states({"pr2": snap})
    assert states["0.1.0"].state is StepState.DONE
    assert states["0.1.1"].state is StepState.NOT_NEEDED
    assert states["0.0"].state is StepState.WAITING


def test_events_show_a_claim_before_any_state_does_and_a_lost_claim_waits_again():
    snaps = {"pr2": snapshot("pr2"), "baxter": snapshot("baxter")}
    states = step_states(snaps, [StepEvent("baxter", "claim", "0.0")])
    assert (states["0.0"].state, states["0.0"].robot) == (StepState.HELD, "baxter")
    states = step_states(snaps, [StepEvent("baxter", "claim", "0.0"), StepEvent("pr2", "lost", "0.0")])
    assert states["0.0"].robot == "baxter"  # pr2 losing a claim does not free baxter's
    states = step_states(snaps, [StepEvent("baxter", "claim", "0.0"), StepEvent("baxter", "lost", "0.0")])
    assert states["0.0"].state is StepState.WAITING
    states = step_states(snaps, [StepEvent("baxter", "start", "0.0"), StepEvent("baxter", "done", "0.0"),
                                 StepEvent("baxter", "failed", "0.0")])
    assert (states["0.0"].state, states["0.0"].robot) == (StepState.DONE, "baxter")
