"""Who did what, when: executions of behaviour leaves, the checks a run must pass, and tables.

A run (live, simulated, or replayed from a bag) comes down to a list of :class:`Execution` records:
one per attempt of one robot at one behaviour leaf. Everything a reviewer asks of an allocation
architecture can be answered from that list alone, so the same checks run on ``run_experiment`` JSON,
on property tests and on bags:

* order on the *team* timeline: work under a goal's child only after its predecessors are done (THEN:
  the earlier children), whichever robots ran them;
* no behaviour done twice, no two robots working on one leaf at once;
* under a goal whose children exclude each other (an OR), one child subtree only;
* no robot ran two behaviours at once;
* a run that claims to be complete satisfies the tree.

Times are seconds from the start of the run. ``end is None`` means the attempt was still under way when
the record stops (a run cut short); such an attempt counts as running until the end of time.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.tree.nodes import Behaviour, Node, TaskTree

# Two times closer than this count as equal: a child that starts in the very cycle its left sibling
# ended is in order, whatever rounding the timestamps went through.
TIME_TOLERANCE_S = 1e-6

OUTCOMES = ("done", "failed", "interrupted", "running")


@dataclass
class Execution:
    """One attempt of one robot at one behaviour leaf.

    ``behavior`` is the leaf label (``"PickAndPlace(Left_Bread)"``), ``object`` its object. ``outcome``
    is one of :data:`OUTCOMES`: ``done`` (the behaviour succeeded), ``failed``, ``interrupted`` (its
    robot stopped or died with it under way; ``end`` is when that was known) or ``running`` (under way
    when the record stops; ``end`` is None). It appears in the JSON form only when it is not ``done``,
    so a clean run's JSON reads exactly ``{"robot", "behavior", "object", "start", "end"}``.
    """

    robot: str
    behavior: str
    object: str
    start: float
    end: float | None
    outcome: str = "done"

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}, got {self.outcome!r}")

    @property
    def success(self) -> bool:
        """The attempt did the step (only a ``done`` one counts for the tree)."""
        return self.outcome == "done"

    @property
    def duration(self) -> float | None:
        return None if self.end is None else self.end - self.start

    @property
    def end_or_inf(self) -> float:
        """The end for interval arithmetic: an attempt without an end is still running."""
        return math.inf if self.end is None else self.end

    def overlaps(self, other: Execution) -> bool:
        """True when the two attempts share some time (touching ends do not count)."""
        return (
            self.start < other.end_or_inf - TIME_TOLERANCE_S
            and other.start < self.end_or_inf - TIME_TOLERANCE_S
        )

    def describe(self) -> str:
        """``PickAndPlace(Cup) on pr2 [1.20-4.50 s]`` for violation messages."""
        end = "still running" if self.end is None else f"{self.end:.2f}"
        outcome = "" if self.outcome in ("done", "running") else f", {self.outcome}"
        return f"{self.behavior} on {self.robot} [{self.start:.2f}-{end} s{outcome}]"

    def to_dict(self) -> dict:
        data: dict = {
            "robot": self.robot,
            "behavior": self.behavior,
            "object": self.object,
            "start": self.start,
            "end": self.end,
        }
        if self.outcome != "done":
            data["outcome"] = self.outcome
        return data

    @classmethod
    def from_dict(cls, data: object, path: str = "execution", file: str | None = None) -> Execution:
        """Parse the JSON form; bad data raises :class:`InputError` naming the field."""
        if not isinstance(data, Mapping):
            raise InputError(file, path, f"expected a mapping, got {type(data).__name__}")
        for key in ("robot", "behavior", "start"):
            if key not in data:
                raise InputError(file, f"{path}.{key}", "missing")
        robot, behavior = data["robot"], data["behavior"]
        for key, value in (("robot", robot), ("behavior", behavior)):
            if not isinstance(value, str) or not value:
                raise InputError(file, f"{path}.{key}", f"expected a non-empty string, got {value!r}")
        obj = data.get("object")
        if obj is None:
            obj = object_of(behavior)
        if not isinstance(obj, str):
            raise InputError(file, f"{path}.object", f"expected a string, got {obj!r}")
        start = _number(data["start"], file, f"{path}.start")
        end = data.get("end")
        end = None if end is None else _number(end, file, f"{path}.end")
        if end is not None and end < start - TIME_TOLERANCE_S:
            raise InputError(file, f"{path}.end", f"ends ({end}) before it starts ({start})")
        outcome = data.get("outcome", "done")
        if outcome not in OUTCOMES:
            raise InputError(file, f"{path}.outcome", f"expected one of {', '.join(OUTCOMES)}, got {outcome!r}")
        return cls(robot, behavior, obj, start, end, outcome)


def _number(value: object, file: str | None, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(file, path, f"expected a finite number, got {value!r}")
    return float(value)


def object_of(label: str) -> str:
    """``"PickAndPlace(Cup)"`` -> ``"Cup"``; a label without parentheses is its own object."""
    if label.endswith(")") and "(" in label:
        return label[label.index("(") + 1 : -1]
    return label


def executions_from_dicts(items: object, file: str | None = None, path: str = "executions") -> list[Execution]:
    """Parse a JSON list of executions (e.g. the ``executions`` field of ``run_experiment``'s output)."""
    if not isinstance(items, list):
        raise InputError(file, path, f"expected a list, got {type(items).__name__}")
    return [Execution.from_dict(item, f"{path}[{i}]", file) for i, item in enumerate(items)]


def makespan_of(executions: Iterable[Execution]) -> float:
    """The latest end (or start, for attempts without an end); 0 for no executions."""
    times = [e.end if e.end is not None else e.start for e in executions]
    return max(times, default=0.0)


# --- satisfaction ---------------------------------------------------------------------------------


def satisfied(tree: TaskTree, done_leaf_labels: Iterable[str]) -> bool:
    """True when the root is complete given the leaves done (each goal as its kind says: AND/THEN need
    every child, OR one)."""
    return tree.root.completed_by(_leaf_ids(tree, done_leaf_labels))


def _leaf_ids(tree: TaskTree, labels: Iterable[str]) -> set[str]:
    """The ids of the leaves named (a label of no leaf of the tree names nothing)."""
    ids = {leaf.label: leaf.id for leaf in tree.leaves}
    return {ids[label] for label in labels if label in ids}


def _missing(node: Node, done: set[str]) -> list[str]:
    """Why ``node`` is not satisfied, given the leaves done (ids), as the deepest parts that are missing."""
    if node.completed_by(done):
        return []
    if node.is_leaf:
        return [f"{node.label} never ran successfully"]
    if node.needed() < len(node.children):  # a choice among alternatives: too few of them are satisfied
        have = sum(child.completed_by(done) for child in node.children)
        options = " | ".join(child.label for child in node.children)
        what = "no child" if have == 0 else f"{have} of the {node.needed()} children it needs"
        return [f"{node.label} has {what} satisfied (options: {options})"]
    return [reason for child in node.children for reason in _missing(child, done)]


def done_time(node: Node, first_success_end: Mapping[str, float]) -> float | None:
    """When the subtree became satisfied on the team timeline, or None if it never did.

    A leaf is done when its first successful execution ended; a goal when its kind says its children's
    done times complete it (AND/THEN: the last child's, OR: the first child's, its chosen branch).
    """
    if node.is_leaf:
        return first_success_end.get(node.label)
    return node.done_time([done_time(child, first_success_end) for child in node.children])


# --- checks ---------------------------------------------------------------------------------------


def check_executions(tree: TaskTree, executions: list[Execution], completed: bool = False) -> list[str]:
    """Every way the run broke the task's rules, as sentences naming leaves, robots and times.

    An empty list means the run is clean. ``completed`` says the run claims to have finished the task;
    only then is an unsatisfied tree a violation (a run cut short is judged on what it did).
    """
    violations: list[str] = []
    leaves: dict[str, Behaviour] = {leaf.label: leaf for leaf in tree.leaves}
    known: list[Execution] = []
    for e in executions:
        if e.behavior in leaves:
            known.append(e)
        else:
            violations.append(f"{e.describe()}: no such behaviour in task '{tree.name}'")
    by_leaf: dict[str, list[Execution]] = defaultdict(list)
    for e in sorted(known, key=lambda x: x.start):
        by_leaf[e.behavior].append(e)

    first_success_end: dict[str, float] = {}
    for label, attempts in by_leaf.items():
        ends = [e.end for e in attempts if e.success and e.end is not None]
        if ends:
            first_success_end[label] = min(ends)

    violations += _check_order(tree, by_leaf, first_success_end)
    violations += _check_leaf_once(by_leaf)
    violations += _check_exclusive(tree, by_leaf)
    violations += _check_robot_serial(known)
    if completed:
        for reason in _missing(tree.root, _leaf_ids(tree, first_success_end)):
            violations.append(f"run reported complete but the task is not satisfied: {reason}")
    return violations


def _check_order(
    tree: TaskTree, by_leaf: Mapping[str, list[Execution]], first_success_end: Mapping[str, float]
) -> list[str]:
    """A leaf under a goal's child starts only after that child's predecessors are done (team timeline):
    for a THEN, child k after children 0..k-1."""
    out = []
    for goal in tree.nodes:
        if goal.is_leaf:
            continue
        position = {child: j for j, child in enumerate(goal.children)}
        done_at = [done_time(child, first_success_end) for child in goal.children]
        for k, child in enumerate(goal.children):
            before = goal.predecessors(child)
            if not before:
                continue
            for leaf in child.leaves():
                for e in by_leaf.get(leaf.label, []):
                    for earlier in before:
                        j = position[earlier]
                        t_done = done_at[j]
                        if t_done is not None and e.start >= t_done - TIME_TOLERANCE_S:
                            continue
                        when = "was never done" if t_done is None else f"was done at {t_done:.2f} s"
                        out.append(
                            f"{goal.kind} order broken in {goal.label}: {e.describe()} (child {k}) started "
                            f"before child {j} ({_short(earlier)}) was done; child {j} {when}"
                        )
                        break  # one message per execution and goal: the earliest unfinished predecessor
    return out


def _check_leaf_once(by_leaf: Mapping[str, list[Execution]]) -> list[str]:
    """No leaf done twice; no two attempts at one leaf at the same time (failed retries are fine)."""
    out = []
    for label, attempts in by_leaf.items():
        wins = [e for e in attempts if e.success]
        if len(wins) > 1:
            runs = "; ".join(e.describe() for e in wins)
            out.append(f"{label} ran successfully {len(wins)} times: {runs}")
        for i, a in enumerate(attempts):
            for b in attempts[i + 1 :]:
                if a.overlaps(b):
                    out.append(f"{label} attempted twice at once: {a.describe()} and {b.describe()}")
    return out


def _check_exclusive(tree: TaskTree, by_leaf: Mapping[str, list[Execution]]) -> list[str]:
    """The work under a goal whose children exclude each other (an OR) comes from one child subtree only.

    Successful leaves under two different children break it; so do attempts under two children that
    overlap in time (two robots each took a branch). A failed attempt in one branch followed later by
    work in another is a recovery, not a violation.
    """
    out = []
    for node in tree.nodes:
        if node.is_leaf or not node.exclusive:
            continue
        per_child = [
            [e for leaf in child.leaves() for e in by_leaf.get(leaf.label, [])] for child in node.children
        ]
        won = [i for i, runs in enumerate(per_child) if any(e.success for e in runs)]
        if len(won) > 1:
            parts = "; ".join(
                f"child {i} ({_short(node.children[i])}): "
                + ", ".join(e.describe() for e in per_child[i] if e.success)
                for i in won
            )
            out.append(f"{node.label} ran {len(won)} child subtrees: {parts}")
            continue
        clash = _overlap_between_children(per_child)
        if clash is not None:
            (i, a), (j, b) = clash
            out.append(
                f"{node.label} worked on two children at once: child {i} {a.describe()} and "
                f"child {j} {b.describe()}"
            )
    return out


def _overlap_between_children(
    per_child: list[list[Execution]],
) -> tuple[tuple[int, Execution], tuple[int, Execution]] | None:
    for i, runs_i in enumerate(per_child):
        for j in range(i + 1, len(per_child)):
            for a in runs_i:
                for b in per_child[j]:
                    if a.overlaps(b):
                        return (i, a), (j, b)
    return None


def _check_robot_serial(executions: list[Execution]) -> list[str]:
    """One behaviour per robot at a time (the work mutex)."""
    out = []
    per_robot: dict[str, list[Execution]] = defaultdict(list)
    for e in executions:
        per_robot[e.robot].append(e)
    for robot, runs in sorted(per_robot.items()):
        runs.sort(key=lambda e: e.start)
        for i, a in enumerate(runs):
            for b in runs[i + 1 :]:
                if b.start >= a.end_or_inf - TIME_TOLERANCE_S:
                    break
                out.append(f"robot {robot} ran two behaviours at once: {a.describe()} and {b.describe()}")
    return out


def _short(node: Node) -> str:
    return node.label if node.is_leaf else f"{node.label}: " + ", ".join(
        leaf.label for leaf in node.leaves()
    )


# --- tables ---------------------------------------------------------------------------------------


def _fmt_time(t: float | None) -> str:
    return "-" if t is None else f"{t:.2f}"


def execution_table(executions: Iterable[Execution], title: str | None = None) -> str:
    """One line per attempt, sorted by start: robot, behaviour, start, end, duration (seconds)."""
    runs = sorted(executions, key=lambda e: (e.start, e.robot))
    header = ("robot", "behaviour", "start", "end", "duration", "")
    rows = [
        (
            e.robot,
            e.behavior,
            _fmt_time(e.start),
            _fmt_time(e.end) if e.end is not None else "running",
            _fmt_time(e.duration),
            "" if e.outcome in ("done", "running") else e.outcome.upper(),
        )
        for e in runs
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    numeric = {2, 3, 4}

    def line(row: tuple[str, ...]) -> str:
        cells = [cell.rjust(w) if i in numeric else cell.ljust(w) for i, (cell, w) in enumerate(zip(row, widths, strict=True))]
        return "  ".join(cells).rstrip()

    lines = [title] if title else []
    lines.append(line(header))
    lines.append("  ".join("-" * w for w in widths[:-1]))
    lines += [line(r) for r in rows]
    if not rows:
        lines.append("(no behaviour ran)")
    return "\n".join(lines)


def rounds(executions: Iterable[Execution]) -> list[list[Execution]]:
    """Group concurrent work into rounds, as in the paper's execution tables.

    Sweep the attempts by start time. An attempt joins the current round when its robot has no
    attempt in that round yet and it overlaps in time with at least one member; otherwise it opens a
    new round. So each round holds at most one attempt per robot, and a round is the work the team
    had under way together: with two robots working in lock-step each row reads
    ``robot_a:obj, robot_b:obj``; a robot that starts its next behaviour while its teammate is still
    busy opens the next round.
    """
    result: list[list[Execution]] = []
    for e in sorted(executions, key=lambda x: (x.start, x.robot)):
        current = result[-1] if result else None
        if (
            current is not None
            and all(m.robot != e.robot for m in current)
            and any(m.overlaps(e) for m in current)
        ):
            current.append(e)
        else:
            result.append([e])
    return result


def paper_table(executions: Iterable[Execution]) -> str:
    """The paper's form: ``1 | baxter:Left_Bread, pr2:Lettuce``, one row per round."""
    groups = rounds(executions)
    if not groups:
        return "(no behaviour ran)"
    width = len(str(len(groups)))
    lines = []
    for number, group in enumerate(groups, start=1):
        cells = ", ".join(
            f"{e.robot}:{e.object}" + ("" if e.success else f" ({e.outcome})")
            for e in sorted(group, key=lambda x: x.robot)
        )
        lines.append(f"{str(number).rjust(width)} | {cells}")
    return "\n".join(lines)


def _busy_time(runs: list[Execution], horizon: float) -> float:
    """Length of the union of the attempts' intervals, clipped to [0, horizon]."""
    spans = sorted((max(0.0, e.start), min(horizon, e.end_or_inf)) for e in runs)
    busy, cur_start, cur_end = 0.0, None, None
    for start, end in spans:
        if end <= start:
            continue
        if cur_end is None or start > cur_end:
            if cur_end is not None:
                busy += cur_end - cur_start
            cur_start, cur_end = start, end
        else:
            cur_end = max(cur_end, end)
    if cur_end is not None:
        busy += cur_end - cur_start
    return busy


def summary(executions: Iterable[Execution], makespan: float, robots: Iterable[str] = ()) -> dict:
    """Makespan and, per robot, busy time (union of its attempts), idle time and attempt counts.

    ``robots`` names team members that might have done nothing, so they still appear (all idle).
    """
    runs = list(executions)
    names = sorted(set(robots) | {e.robot for e in runs})
    per_robot = {}
    for name in names:
        mine = [e for e in runs if e.robot == name]
        busy = _busy_time(mine, makespan)
        per_robot[name] = {
            "busy": busy,
            "idle": max(0.0, makespan - busy),
            "behaviours": sum(1 for e in mine if e.success),
            "failed": sum(1 for e in mine if e.outcome in ("failed", "interrupted")),
        }
    return {"makespan": makespan, "robots": per_robot}


def summary_table(info: Mapping) -> str:
    """``summary()`` as text: makespan, then one aligned line per robot."""
    lines = [f"makespan: {info['makespan']:.2f} s"]
    robots = info["robots"]
    width = max((len(r) for r in robots), default=0)
    for name, row in robots.items():
        lines.append(
            f"  {name.ljust(width)}  busy {row['busy']:7.2f} s  idle {row['idle']:7.2f} s  "
            f"behaviours {row['behaviours']}" + (f"  failed {row['failed']}" if row["failed"] else "")
        )
    return "\n".join(lines)
