"""Reservations on their own: the choice now and as if, the 'closer' judgement of a teammate's claim, when
a robot reserves and when a won reservation is given up."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from robot_parts import Emitted, SentLink

from multi_robot_task_tree.robot import allocation
from multi_robot_task_tree.robot.claims import ClaimBook, ClaimIds
from multi_robot_task_tree.robot.clocks import FakeClock
from multi_robot_task_tree.robot.local_tree import LocalTree
from multi_robot_task_tree.robot.reservations import Reservations
from multi_robot_task_tree.robot.teammates import Roster
from multi_robot_task_tree.robot.tuning import ControllerParams
from multi_robot_task_tree.tree.loader import parse_task
from multi_robot_task_tree.tree.nodes import STATE_FIELDS

CHAIN = {"name": "chain", "root": {"THEN": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}
EITHER = {"name": "either", "root": {"OR": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}


class Recording(allocation.NearestFirst):
    """The paper's rule, keeping every View it was asked with."""

    def __init__(self) -> None:
        self.views: list[allocation.View] = []

    def choose(self, view: allocation.View):
        self.views.append(view)
        return super().choose(view)


class Executor:
    gripper = (0.0, 0.0, 0.8)

    def __init__(self) -> None:
        self.end: float | None = None

    def gripper_position(self):
        return self.gripper

    def ends_at(self):
        return self.end

    def position_at_end(self):
        return (0.3, 0.0, 0.8)


@dataclass
class Status:
    busy: bool = False
    complete: bool = False
    begun: bool = True


class Harness:
    def __init__(self, doc: dict, potentials: dict[str, float], **params):
        self.sim, self.wall = FakeClock(0.0), FakeClock(100.0)
        self.params = ControllerParams(**params)
        tree = parse_task(doc)
        self.claims, self.executor, self.allocator = ClaimBook("pr2", tree), Executor(), Recording()
        self.local = LocalTree(tree, self.claims, self.params, self.sim,
                               potential_of=lambda leaf: potentials[leaf.obj])
        self.roster = Roster("pr2", ["pr2", "baxter"], link=SentLink(), params=self.params,
                             tree_digest=tree.digest(), ids=ClaimIds(1), claims=self.claims, status=Status(),
                             emit=Emitted(), stats={}, wall_clock=self.wall, on_gone=lambda name: None)
        self.roster.mark_synced("baxter")
        self.blocked: set[str] = set()
        self.reservations = Reservations("pr2", self.local, self.claims, self.allocator, self.roster, self.params,
                                         self.executor, self.sim, self.wall,
                                         may_take=lambda leaf: leaf.id not in self.blocked)
        self.leaves = {leaf.obj: leaf for leaf in tree.leaves}
        self.local.begin()
        self.local.refresh(cycles=self.local.due_cycles())

    def warm(self, periods: int = 3) -> None:
        self.sim.advance(periods * self.params.period)
        self.local.refresh(cycles=self.local.due_cycles())

    def run(self, obj: str) -> None:
        """This robot runs the leaf of ``obj`` (its claim won alone), ending in a second of team time."""
        self.claims.start_claim(self.leaves[obj], 7, 1.0, set(), self.wall())
        self.claims.begin_running()
        self.executor.end = self.sim.now() + 1.0
        self.local.refresh()


def state_of(h: Harness) -> list[tuple]:
    return [tuple(getattr(n.state, f) for f in STATE_FIELDS) + (n.taken,) for n in h.local.tree.nodes]


def test_the_choice_now_is_the_rules_pick_among_the_candidates_with_what_the_robot_knows():
    h = Harness(EITHER, {"Cup": 1.0, "Tea": 2.0})
    h.warm()
    choice = h.reservations.choose()
    assert choice.leaf is h.leaves["Tea"] and choice.potential == 2.0
    view = h.allocator.views[-1]
    assert view.now == h.sim.now() and view.wall == h.wall() and view.position == Executor.gripper
    assert view.teammates == ("baxter",) and view.able == frozenset({h.leaves["Cup"].id, h.leaves["Tea"].id})
    h.blocked.add(h.leaves["Tea"].id)
    h.reservations.choose()
    assert h.allocator.views[-1].able == frozenset({h.leaves["Cup"].id})


def test_the_as_if_choice_counts_its_step_done_plans_from_its_end_and_leaves_no_trace():
    h = Harness(CHAIN, {"Cup": 1.0, "Tea": 1.0})
    h.warm()
    h.run("Cup")
    before, done_before = state_of(h), dict(h.claims.done)
    ends = h.executor.end
    choice = h.reservations.choose((h.leaves["Cup"].id,), (0.3, 0.0, 0.8), ends)
    assert choice is not None and choice.leaf is h.leaves["Tea"]
    view = h.allocator.views[-1]
    assert view.now == ends and view.position == (0.3, 0.0, 0.8) and view.done == {h.leaves["Cup"].id: "pr2"}
    assert state_of(h) == before and h.claims.done == done_before  # the robot's own view: as it was
    assert h.reservations.choose() is None  # and judged now, the Tea waits for the Cup
    assert h.allocator.views[-1].position == Executor.gripper and h.allocator.views[-1].now == h.sim.now()


@pytest.mark.parametrize(("ahead_s", "judged"), [(None, False), (-1.0, False), (0.0, False), (0.3, True),
                                                 (0.65, True), (0.66, False), (1e308, False)])
def test_a_teammates_reservation_is_judged_for_its_time_only_within_a_reservations_reach(ahead_s, judged):
    h = Harness(CHAIN, {"Cup": 1.0, "Tea": 1.0})  # reach: reserve_lead_s 0.15 + claim_timeout_s 0.5
    at = None if ahead_s is None else h.sim.now() + ahead_s
    assert h.reservations.judged_at(at) == (at if judged else None)


def test_a_free_robot_outranks_a_claimant_on_its_own_pick_or_a_rival_branch_only_with_a_higher_priority():
    h = Harness(EITHER, {"Cup": 2.0, "Tea": 0.0})
    h.warm()
    cup, tea = h.leaves["Cup"].id, h.leaves["Tea"].id
    assert h.reservations.outranks(cup, "baxter", 1.0)
    assert h.reservations.outranks(tea, "baxter", 1.0)  # another branch of the OR its pick is in
    assert not h.reservations.outranks(cup, "baxter", 3.0)
    assert not h.reservations.outranks(cup, "baxter", 2.0)  # a tie: 'baxter' sorts before 'pr2'
    assert h.reservations.outranks(cup, "youbot", 2.0)
    h.claims.on_claim("nao", cup, 3, 0.1)  # granted to a third robot: this one may not claim it
    assert not h.reservations.outranks(cup, "baxter", 1.0)


def test_a_busy_unsynced_or_not_yet_begun_robot_stands_in_no_ones_way():
    h = Harness(EITHER, {"Cup": 2.0, "Tea": 0.0})
    h.warm()
    cup = h.leaves["Cup"].id
    h.roster.members["baxter"].synced = False
    assert not h.reservations.outranks(cup, "baxter", 1.0)
    h.roster.mark_synced("baxter")
    h.local.spread_at = None
    assert not h.reservations.outranks(cup, "baxter", 1.0)
    h.local.begin()
    h.run("Tea")
    assert not h.reservations.outranks(cup, "baxter", 1.0)


def test_a_reservation_is_looked_for_once_per_running_step_near_its_end():
    h = Harness(CHAIN, {"Cup": 1.0, "Tea": 1.0}, reserve_lead_s=0.15)
    assert not h.reservations.may_reserve()  # free
    h.run("Cup")
    assert h.reservations.may_reserve() and not h.reservations.due()
    h.sim.advance(0.9)
    assert h.reservations.due()
    assert h.reservations.next_reservation() == ((h.leaves["Cup"].id,), (0.3, 0.0, 0.8), h.executor.end)
    assert not h.reservations.may_reserve()  # looked for: not again for this step


def test_with_no_lead_or_an_executor_that_cannot_say_there_is_no_reservation():
    h = Harness(CHAIN, {"Cup": 1.0, "Tea": 1.0}, reserve_lead_s=0.0)
    h.run("Cup")
    assert not h.reservations.may_reserve()
    h = Harness(CHAIN, {"Cup": 1.0, "Tea": 1.0})
    h.run("Cup")
    h.executor.end = None
    assert h.reservations.next_reservation() is None


def test_a_won_reservation_is_given_up_when_its_step_before_fails_or_it_outlasts_its_time():
    h = Harness(CHAIN, {"Cup": 1.0, "Tea": 1.0})
    h.run("Cup")
    cup, tea = h.leaves["Cup"], h.leaves["Tea"]
    own = h.claims.start_claim(tea, 8, 1.0, set(), h.wall(), after=(cup.id,), at=h.executor.end)
    assert own.won and h.reservations.reason_to_give_up(own, h.wall()) is None  # the Cup runs
    assert h.reservations.expires(own) == pytest.approx(h.wall() + 0.5 + 0.15)
    assert h.reservations.reason_to_give_up(own, h.wall() + 0.7) == "the tree did not allow it in time"
    h.claims.end_running()  # the Cup failed: nobody holds it, nobody did it
    assert h.reservations.reason_to_give_up(own, h.wall()) == "PickAndPlace(Cup) did not finish"
