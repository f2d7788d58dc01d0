"""What the world decides, part by part: WorldGate before this robot's own start, DoneNews before a
teammate's 'done' is believed. Fake worlds, recording links, fake clocks."""

from __future__ import annotations

from robot_parts import Emitted, SentLink

from multi_robot_task_tree.robot.claims import ClaimBook, ClaimIds
from multi_robot_task_tree.robot.clocks import FakeClock
from multi_robot_task_tree.robot.done_news import DoneNews
from multi_robot_task_tree.robot.events import EventKind as K
from multi_robot_task_tree.robot.tuning import ControllerParams
from multi_robot_task_tree.robot.world_gate import WorldGate
from multi_robot_task_tree.tree.loader import parse_task

EITHER = {"name": "either", "root": {"OR": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}


class Answer:
    def __init__(self, ok: bool, reason: str):
        self.ok, self.reason = ok, reason

    def __bool__(self) -> bool:
        return self.ok


class World:
    """Each object 'table', 'held' or 'place'."""

    def __init__(self) -> None:
        self.where = {"Cup": "table", "Tea": "table"}

    def may_start(self, leaf):
        return Answer(self.where[leaf.obj] == "table", f"{leaf.obj} is {self.where[leaf.obj]}")

    def is_done(self, leaf):
        return Answer(self.where[leaf.obj] == "place", f"{leaf.obj} is {self.where[leaf.obj]}")

    def under_way(self, leaf):
        return Answer(self.where[leaf.obj] == "held", f"{leaf.obj} is {self.where[leaf.obj]}")


class Parts:
    def __init__(self, world: World | None, **params):
        self.tree = parse_task(EITHER)
        self.cup, self.tea = self.tree.leaves
        self.leaves = {leaf.id: leaf for leaf in self.tree.leaves}
        self.world, self.wall, self.link, self.emitted = world, FakeClock(100.0), SentLink(), Emitted()
        self.claims, self.params = ClaimBook("pr2", self.tree), ControllerParams(**params)
        self.refreshed, self.applied = [], []
        self.stats = {"world_blocked": 0, "world_done": 0, "done_refused": 0}
        common = {"params": self.params, "emit": self.emitted, "stats": self.stats, "wall_clock": self.wall}
        self.gate = WorldGate("pr2", world, self.claims, ClaimIds(4), self.leaves, link=self.link,
                              refresh=lambda: self.refreshed.append(True), **common)
        self.news = DoneNews("pr2", self.claims, self.leaves, world, apply=self.applied.append, **common)


def test_without_a_world_every_start_is_allowed_and_every_done_believed():
    p = Parts(None)
    assert p.gate.allows(p.cup) and not p.gate.held_back(p.cup)
    p.news.on_done("baxter", {"node": p.cup.id})
    assert p.claims.done == {p.cup.id: "baxter"} and p.emitted.events == [(K.PEER_DONE, p.cup.id, "baxter", 0, "")]


def test_a_leaf_the_world_holds_back_is_not_claimed_again_for_a_while():
    p = Parts(World(), world_retry_s=0.5)
    p.world.where["Cup"] = "held"
    assert not p.gate.allows(p.cup)
    assert p.gate.held_back(p.cup) and p.stats["world_blocked"] == 1 and p.gate.deadlines(p.wall()) == [100.5]
    p.wall.advance(0.5)
    assert not p.gate.held_back(p.cup) and p.gate.deadlines(p.wall()) == []


def test_a_leaf_whose_effect_is_there_is_done_without_work_and_the_team_hears_so():
    p = Parts(World())
    p.world.where["Cup"] = "place"
    assert not p.gate.allows(p.cup)
    assert p.cup.state.done and p.claims.done == {p.cup.id: "pr2"} and p.stats["world_done"] == 1
    assert p.link.sent == [(None, {"type": "done", "node": p.cup.id, "claim": 4001})] and p.refreshed
    assert p.emitted.events == [(K.WORLD_DONE, p.cup.id, "", 0, "Cup is place")]


def test_a_leaf_of_an_or_whose_other_branch_is_under_way_or_done_in_the_world_does_not_start():
    p = Parts(World())
    p.world.where["Tea"] = "held"
    assert not p.gate.allows(p.cup) and p.gate.held_back(p.cup) and p.claims.done == {}
    p.world.where["Tea"] = "place"
    p.wall.advance(1.0)
    assert not p.gate.allows(p.cup) and p.claims.done == {p.tea.id: "pr2"}  # the OR is decided


def test_a_done_the_world_does_not_show_waits_for_the_grace_then_is_refused_once():
    p = Parts(World(), done_grace_s=1.0)
    p.news.hear("baxter", p.cup.id)
    assert p.claims.done == {} and p.news.unconfirmed == {p.cup.id: ("baxter", 100.0, False)}
    p.wall.advance(0.5)
    p.news.recheck(p.wall())
    assert p.emitted.events == []
    p.wall.advance(0.5)
    p.news.recheck(p.wall())
    p.news.recheck(p.wall())
    assert p.stats["done_refused"] == 1 and p.claims.done == {}
    assert p.emitted.events == [(K.PEER_DONE_REFUSED, p.cup.id, "baxter", 0, "Cup is table")]
    p.news.hear("nao", p.cup.id)  # another robot's word is checked anew
    assert p.news.unconfirmed[p.cup.id] == ("nao", 101.0, False)


def test_a_done_the_world_shows_a_moment_later_is_believed():
    p = Parts(World())
    p.news.hear_digest([[p.cup.id, "nao"]])
    p.world.where["Cup"] = "place"
    p.news.recheck(p.wall())
    assert p.claims.done == {p.cup.id: "nao"} and p.news.unconfirmed == {}
    assert p.emitted.events == [(K.PEER_DONE, p.cup.id, "nao", 0, "")] and len(p.applied) == 1


def test_states_count_only_the_done_leaves_their_sender_owns():
    p = Parts(None)
    status = {"activation_level": 0.0, "activation_potential": 0.0, "active": False, "peer_active": False,
              "peer_done": True}
    p.news.on_states("baxter", {"nodes": [
        {"node": "0", "done": True, "owner": "", **status},  # a goal: not a leaf
        {"node": p.cup.id, "done": True, "owner": "nao", **status},  # another robot's: not baxter's word
        {"node": p.tea.id, "done": True, "owner": "baxter", **status}]})
    assert p.claims.done == {p.tea.id: "baxter"}
