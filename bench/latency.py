"""When each step became possible, from a run's executions alone: the decision-latency arithmetic.

A step (leaf) may start once (a) every leaf that must precede it is done — the leaves under earlier
children of each THEN above it; an earlier child that is an OR is done when one of its children is — and
(b) the robot that ran it was free: its previous execution had ended (or the run had just begun). The
later of the two is the step's *ready* time; its decision latency is its logged start minus that.
Everything is read from the logged times, so the figure includes the loop's sampling of a finished
behaviour as well as the claim round trip.
"""

from __future__ import annotations

from multi_robot_task_tree.tree.nodes import Node, TaskTree


def done_times(tree: TaskTree, executions: list[dict]) -> dict[str, float | None]:
    """Node id -> when the node was done on the team (None: never)."""
    end_of = {e["behavior"]: e["end"] for e in executions
              if e.get("end") is not None and e.get("outcome", "done") == "done"}
    out: dict[str, float | None] = {}
    for node in reversed(tree.nodes):
        if node.is_leaf:
            out[node.id] = end_of.get(node.label)
            continue
        out[node.id] = node.done_time([out[c.id] for c in node.children])
    return out


def allowed_time(leaf: Node, done: dict[str, float | None]) -> float:
    """The latest done time of ``leaf``'s prerequisites (the earlier children of every THEN above it; 0 if
    none, and one never done does not count)."""
    return max([0.0] + [t for node in leaf.prerequisites() if (t := done[node.id]) is not None])


def decision_latencies(tree: TaskTree, executions: list[dict]) -> list[dict]:
    """One record per started execution: ready time, start, latency (simulated seconds), what set it."""
    done = done_times(tree, executions)
    previous_end: dict[str, float] = {}
    out = []
    for e in sorted(executions, key=lambda e: (e["start"], e["robot"])):
        leaf = tree.by_label[e["behavior"]]
        allowed = allowed_time(leaf, done)
        free = previous_end.get(e["robot"], 0.0)
        ready = max(allowed, free)
        out.append({"robot": e["robot"], "behavior": e["behavior"], "ready": ready, "start": e["start"],
                    "latency": e["start"] - ready,
                    "waited_for": "run start" if ready == 0.0 else ("predecessor" if allowed >= free else "robot")})
        if e.get("end") is not None:
            previous_end[e["robot"]] = e["end"]
    return out
