"""Task-tree nodes: the behaviour leaf, the goal base class every goal kind derives from, the tree.

Every robot of a team builds the same tree from the same task file, so a node's ``id`` (its dotted
pre-order path) names the same node on every robot: that is what makes two nodes *peers*.

A goal kind owns its rules, as py_trees' composites own theirs: which children it lets work on now, how
it shares the activation it receives, how it combines its children's potentials and work, when it is
complete, which children must be done before another may start, and whether its children exclude each
other. :class:`Goal` states these rules with the defaults most kinds share; the kinds themselves (THEN,
AND, OR) and the registry that maps a task-file keyword to a kind are in
:mod:`multi_robot_task_tree.tree.goals`. Everything else (activation, claims, the timeline checks, the
planners, the views) asks the node and never tests its kind.

Three walks over the whole tree are built here from those rules, because every part that plans or
judges a team's work needs the same answers and must not work them out again: whether a subtree is
complete given the leaves done (:meth:`Node.completed_by`), which nodes must be complete before work
under a node may start (:meth:`Node.prerequisites`, and :meth:`TaskTree.predecessors` over a set of
leaves), and which children of a goal may still complete it (:meth:`Goal.choices`, from which
:mod:`~multi_robot_task_tree.tree.resolutions` builds the sets of leaves that complete a task).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import ClassVar


@dataclass
class NodeState:
    """One robot's view of one node: the record the tree holds, the ``NodeState`` message carries (field
    for field, after ``id``, ``label`` and ``kind``) and the analysis reads back."""

    activation_level: float = 0.0  # priority given by the parent (top-down)
    activation_potential: float = 0.0  # how cheap the node is for this robot (bottom-up)
    active: bool = False  # this robot works on it (leaf) / inside it (goal)
    done: bool = False  # this robot finished it (leaf) / the goal is complete on the team
    peer_active: bool = False  # active on this robot or on any peer
    peer_done: bool = False  # done on this robot or on any peer
    owner: str = ""  # the robot that holds or held the leaf; "" when none

    @classmethod
    def from_fields(cls, source: object) -> NodeState:
        """The state from any object with these attribute names: a rospy or ``rosbags`` message."""
        return cls(
            activation_level=float(source.activation_level),
            activation_potential=float(source.activation_potential),
            active=bool(source.active),
            done=bool(source.done),
            peer_active=bool(source.peer_active),
            peer_done=bool(source.peer_done),
            owner=str(source.owner),
        )


STATE_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(NodeState))


def state_fields(state: NodeState) -> dict[str, object]:
    """The state as message fields (the names of :class:`NodeState`)."""
    return {name: getattr(state, name) for name in STATE_FIELDS}


class Node:
    """A node of the task tree. ``id``, ``index`` and ``parent`` are set by :class:`TaskTree`."""

    kind: ClassVar[str]  # the task-file keyword ("THEN") or "BEHAVIOUR"; what messages carry
    is_leaf: ClassVar[bool] = False
    # How views draw the kind: a console mark in py_trees' style and a Graphviz shape.
    symbol: ClassVar[str] = "(?)"
    shape: ClassVar[str] = "box"

    def __init__(self, children: list[Node] | None = None):
        self.children: list[Node] = list(children or [])
        self.parent: Node | None = None
        self.id: str = ""
        self.index: int = -1
        self.state = NodeState()
        # Some leaf under this node is active or done somewhere on the team: what closes the other
        # branches of an OR above it. Derived each cycle by activation.refresh_goals.
        self.taken: bool = False

    @property
    def label(self) -> str:
        return f"{self.kind} {self.id}"

    def ancestors(self) -> list[Node]:
        """Parents from this node's parent up to the root."""
        chain, node = [], self.parent
        while node is not None:
            chain.append(node)
            node = node.parent
        return chain

    def leaves(self) -> list[Behaviour]:
        """The behaviour leaves under this node, in pre-order."""
        if isinstance(self, Behaviour):
            return [self]
        return [leaf for child in self.children for leaf in child.leaves()]

    def completed_by(self, done: Collection[str]) -> bool:
        """Is this subtree complete when the leaves ``done`` (ids) are? Each node answers for its own kind
        (a leaf: it is among them; a goal: its :meth:`Goal.complete` over its children's answers), so a
        kind registered anywhere is judged by its own rule."""
        raise NotImplementedError

    def begun(self, taken: Collection[str]) -> bool:
        """Has work begun under this node, given the leaves ``taken`` (ids: started or done)?"""
        return any(child.begun(taken) for child in self.children)

    def prerequisites(self) -> list[Node]:
        """The nodes that must be complete before work under this one may start: the predecessors that
        each goal above gives the branch this node is in (THEN: its earlier children), nearest goal first.

        One walk for everything that orders work (planners, the latency arithmetic), so a kind's
        :meth:`Goal.predecessors` is the only place its order is stated.
        """
        before: list[Node] = []
        child: Node = self
        for parent in self.ancestors():
            before += parent.predecessors(child)
            child = parent
        return before

    def structure(self) -> object:
        """A plain, canonical description of the subtree (for digests and messages)."""
        return {self.kind: [child.structure() for child in self.children]}

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.id or '?'} {self.label}>"


class Behaviour(Node):
    """A leaf: physical work such as ``PickAndPlace(Cup)``."""

    kind = "BEHAVIOUR"
    is_leaf = True
    symbol = "-->"
    shape = "ellipse"

    def __init__(self, behaviour: str, obj: str):
        super().__init__([])
        self.behaviour = behaviour
        self.obj = obj

    @classmethod
    def from_label(cls, label: str) -> Behaviour:
        """The inverse of :attr:`label`: ``"PickAndPlace(Cup)"`` -> ``Behaviour("PickAndPlace", "Cup")``."""
        if not (label.endswith(")") and "(" in label and label.index("(") > 0):
            raise ValueError(f"leaf label {label!r} is not of the form Behaviour(Object)")
        cut = label.index("(")
        return cls(label[:cut], label[cut + 1 : -1])

    @property
    def label(self) -> str:
        return f"{self.behaviour}({self.obj})"

    def completed_by(self, done: Collection[str]) -> bool:
        return self.id in done

    def begun(self, taken: Collection[str]) -> bool:
        return self.id in taken

    def structure(self) -> object:
        return self.label


class Goal(Node):
    """A goal over its children. Subclasses are the goal kinds; each one states its rules here.

    Two groups of rules. What the *team* must achieve (read from the task alone, and checked on a run's
    timeline): :meth:`needed`, :meth:`complete`, :meth:`done_time`, :meth:`predecessors`,
    :attr:`exclusive`, and :meth:`choices` (derived from them). What *one robot* does with it each cycle
    (reading the children's ``state`` and ``taken``, which the controller and
    :func:`~multi_robot_task_tree.tree.activation.refresh_goals` keep): :meth:`allowed_children`,
    :meth:`share`, :meth:`potential`, :meth:`work` and :meth:`detours`.
    """

    # The children's subtrees exclude each other on the team: once work under one child has begun
    # anywhere, no robot may work under another (claims treat their leaves as conflicting, and a
    # timeline with work under two of them is broken).
    exclusive: ClassVar[bool] = False
    min_children: ClassVar[int] = 1  # fewer is an error in the task file

    # --- what the team must achieve -------------------------------------------------------------------
    def needed(self) -> int:
        """How many children must be complete for this goal to be complete (default: all)."""
        return len(self.children)

    def complete(self, done: Sequence[bool]) -> bool:
        """Is the goal complete, given which of its children are (``done[i]`` for ``children[i]``)?"""
        return sum(done) >= self.needed()

    def done_time(self, times: Sequence[float | None]) -> float | None:
        """When the goal became complete, given when each child did (None: never), or None."""
        known = sorted(t for t in times if t is not None)
        for t in known:
            if self.complete([c is not None and c <= t for c in times]):
                return t
        return None

    def predecessors(self, child: Node) -> list[Node]:
        """The children that must be complete before work under ``child`` may start (default: none)."""
        return []

    def completed_by(self, done: Collection[str]) -> bool:
        return self.complete([child.completed_by(done) for child in self.children])

    def choices(self, done: Collection[str], taken: Collection[str]) -> list[tuple[Node, ...]]:
        """The sets of open children whose completion would complete this goal, given the leaves ``done``
        and ``taken`` (ids; taken: started or done), each in tree order: every set of as many open
        children as it still needs (:meth:`needed`) that keeps the children work has begun under.

        Begun work is kept because the kinds close the rest around it: under an :attr:`exclusive` goal
        (OR) the first child work has begun under closes the others; a goal that needs k of its children
        lets only the taken ones on once k are taken. A kind whose :meth:`complete` is not a count of
        children overrides this too.
        """
        open_children = [c for c in self.children if not c.completed_by(done)]
        wanted = max(self.needed() - (len(self.children) - len(open_children)), 0)
        if wanted >= len(open_children) and not self.exclusive:
            return list(itertools.combinations(open_children, wanted))  # nothing to choose (THEN, AND)
        begun = [c for c in open_children if c.begun(taken)]
        if self.exclusive:
            begun = begun[:1]
            rest = [] if begun else open_children
        else:
            rest = [c for c in open_children if c not in begun]
        if len(begun) >= wanted:
            return list(itertools.combinations(begun, wanted))
        return [tuple(c for c in open_children if c in begun or c in extra)
                for extra in itertools.combinations(rest, wanted - len(begun))]

    # --- what one robot does with it, each cycle ------------------------------------------------------
    def allowed_children(self) -> list[Node]:
        """The children this goal lets work on now (none once it is complete)."""
        raise NotImplementedError

    def share(self, inflow: float, allowed: int) -> float:
        """The activation each of the ``allowed`` children receives of this goal's ``inflow`` (default:
        all of it)."""
        return inflow

    def potential(self, allowed: list[Node]) -> float:
        """This goal's activation potential from its allowed children's (``allowed`` is not empty)."""
        raise NotImplementedError

    def work(self, child_work: Sequence[float]) -> float:
        """The work left to complete the goal, given each child's (default: the sum)."""
        return sum(child_work)

    def detours(self, child_work: Sequence[float]) -> list[float]:
        """For a goal still choosing among its children: the extra work each child's branch costs over
        the cheapest (``[]``: no choice to make, the default)."""
        return []


class TaskTree:
    """A whole task: the root plus the indexes every other part looks nodes up by."""

    def __init__(self, name: str, root: Node):
        self.name = name
        self.root = root
        self.nodes: list[Node] = []
        self._number(root, parent=None, node_id="0")
        self.leaves: list[Behaviour] = [n for n in self.nodes if isinstance(n, Behaviour)]
        self.by_id: dict[str, Node] = {n.id: n for n in self.nodes}
        self.by_label: dict[str, Node] = {n.label: n for n in self.nodes}
        self.objects: list[str] = [leaf.obj for leaf in self.leaves]

    def _number(self, node: Node, parent: Node | None, node_id: str) -> None:
        # Iterative pre-order would be faster for huge trees, but depth is small in practice and
        # the recursion keeps the numbering rule obvious: a child's id is its parent's plus its position.
        node.parent = parent
        node.id = node_id
        node.index = len(self.nodes)
        self.nodes.append(node)
        for position, child in enumerate(node.children):
            self._number(child, node, f"{node_id}.{position}")

    def predecessors(self, leaves: Collection[str]) -> dict[str, frozenset[str]]:
        """For each of ``leaves`` (ids), those of ``leaves`` that must end before it starts: the ones under
        its :meth:`~Node.prerequisites`. What a schedule of a chosen set of leaves (one resolution of the
        task's alternatives) orders its steps by."""
        return {leaf_id: frozenset(x.id for node in self.by_id[leaf_id].prerequisites() for x in node.leaves()
                                   if x.id in leaves)
                for leaf_id in leaves}

    def digest(self) -> str:
        """SHA-256 of the canonical structure: robots refuse a peer whose tree differs."""
        canonical = json.dumps({"name": self.name, "root": self.root.structure()}, sort_keys=True)
        return hashlib.sha256(canonical.encode()).hexdigest()

    def __len__(self) -> int:
        return len(self.nodes)

    def __repr__(self) -> str:
        return f"<TaskTree {self.name}: {len(self.nodes)} nodes, {len(self.leaves)} leaves>"
