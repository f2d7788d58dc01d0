"""The local tree on its own: flags from the claim book, incremental refreshes equal to whole ones,
spreading per period of team time, potentials only where they count, OR detours, the as-if snapshot."""

from __future__ import annotations

import random

import pytest

from multi_robot_task_tree.instances import random_tree
from multi_robot_task_tree.robot.claims import ClaimBook
from multi_robot_task_tree.robot.clocks import FakeClock
from multi_robot_task_tree.robot.local_tree import LocalTree
from multi_robot_task_tree.robot.tuning import ControllerParams
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.loader import parse_task
from multi_robot_task_tree.tree.nodes import STATE_FIELDS

CHAIN = {"name": "chain", "root": {"THEN": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}
EITHER = {"name": "either", "root": {"OR": ["PickAndPlace(Cup)", {"THEN": ["PickAndPlace(Tea)",
                                                                          "PickAndPlace(Milk)"]}]}}


def local_tree(doc: dict, potential=lambda leaf: 1.0, work=None, loop_hz: float = 20.0, clock=None):
    tree = parse_task(doc)
    claims = ClaimBook("pr2", tree)
    clock = clock or FakeClock(0.0)
    return LocalTree(tree, claims, ControllerParams(loop_hz=loop_hz), clock, potential_of=potential, work=work)


def snapshot(local: LocalTree) -> list[tuple]:
    return [(tuple(getattr(n.state, f) for f in STATE_FIELDS), n.taken) for n in local.tree.nodes]


def derived(local: LocalTree, with_levels: bool = False) -> list[tuple]:
    """What a refresh derives, spreading aside: flags, goals' state and taken, potentials."""
    return [(n.state.peer_done, n.state.peer_active, n.state.owner, n.state.active, n.state.done,
             n.state.activation_potential, n.taken) + ((n.state.activation_level,) if with_levels else ())
            for n in local.tree.nodes]


def random_book_step(rng: random.Random, book: ClaimBook, local: LocalTree, counter: list[int]) -> None:
    """One change a robot's claim book can go through: a teammate's claim granted or released, a leaf
    done, a teammate gone, this robot's own claim made, won, started, ended (its leaf active while it
    runs, as the controller sets it)."""
    leaves = local.tree.leaves
    leaf = rng.choice(leaves)
    counter[0] += 1
    move = rng.randrange(7)
    if move == 0:
        book.on_claim(rng.choice(["baxter", "nao"]), leaf.id, counter[0], rng.random())
    elif move == 1 and book.holds:
        robot, claim = rng.choice(sorted(book.holds))
        book.on_release(robot, claim)
    elif move == 2:
        book.on_done(rng.choice(["baxter", "nao", "pr2"]), leaf.id)
    elif move == 3:
        book.peer_gone(rng.choice(["baxter", "nao"]))
    elif move == 4 and book.own is None and book.blocked(leaf.id) is None:
        book.start_claim(leaf, counter[0], rng.random(), set(rng.sample(["baxter", "nao"], rng.randint(0, 2))), 0.0)
    elif move == 5 and book.own is not None:
        for robot in sorted(book.own.waiting_for):
            book.on_grant(robot, book.own.claim)
        if book.running is None and book.own is not None and book.own.won:
            local.leaves[book.begin_running().node].state.active = True
    elif move == 6 and book.running is not None:
        local.leaves[book.end_running().node].state.active = False


@pytest.mark.parametrize("seed", range(25))
def test_an_incremental_refresh_derives_what_a_whole_one_does(seed):
    """Flags are set only for what the book changed, goals only above them, detours only when the flags
    changed: after every change the tree is the one a fresh refresh of the same book gives."""
    rng = random.Random(seed)
    doc = random_tree(rng)
    work = {}
    local = local_tree(doc, potential=lambda leaf: 1.0 + int(leaf.id.replace(".", "")) % 7,
                       work=lambda leaf: work.setdefault(leaf.id, rng.random()))
    local.refresh()
    counter = [0]
    for _ in range(40):
        random_book_step(rng, local.claims, local, counter)
        local.refresh()
        fresh = LocalTree(local.tree, local.claims, local.params, local.team_clock, potential_of=local.potential_of,
                          work=local.work)
        ours = derived(local)
        fresh.refresh()  # the first refresh of a tree sets every leaf's flags and derives every goal
        assert ours == derived(fresh)
        activation.refresh_goals(local.tree)
        assert ours == derived(local)


def test_the_first_refresh_spreads_one_period_and_then_one_per_period_of_team_time():
    clock = FakeClock(0.0)
    local = local_tree(CHAIN, clock=clock)
    local.begin()
    assert local.begun and local.due_cycles() == 1 and local.due_cycles() == 0
    clock.advance(0.125)  # two and a half periods at 20 Hz
    assert local.due_cycles() == 2
    clock.advance(0.025)
    assert local.due_cycles() == 1
    assert local.periods_until(clock.now() + 0.1) == 2 and local.periods_until(None) == 0


def test_many_periods_at_once_give_the_levels_of_as_many_spreads():
    one_by_one, at_once = local_tree(CHAIN), local_tree(CHAIN)
    for local in (one_by_one, at_once):
        local.refresh()
    for _ in range(40):
        one_by_one.refresh(cycles=1)
    at_once.refresh(cycles=40)
    levels = [n.state.activation_level for n in at_once.tree.nodes]
    assert levels == pytest.approx([n.state.activation_level for n in one_by_one.tree.nodes], rel=1e-9)
    assert levels[1] > 1.0 and levels[2] == 0.0  # the Tea waits for the Cup


def test_potentials_only_while_free_and_only_for_the_leaves_the_tree_allows():
    asked = []
    local = local_tree(CHAIN, potential=lambda leaf: asked.append(leaf.label) or 2.0)
    local.refresh()
    assert asked == ["PickAndPlace(Cup)"]  # the THEN allows its first child only
    cup, tea = local.tree.leaves
    assert (cup.state.activation_potential, tea.state.activation_potential) == (2.0, 0.0)
    book = local.claims
    book.start_claim(cup, 1, 2.0, set(), 0.0)
    book.begin_running()
    asked.clear()
    local.refresh()
    assert asked == []  # busy: nothing is computed that would be stale when it is free
    local.refresh(free=True)
    assert asked == []  # the Cup is held (by this robot): the Tea is not allowed yet either
    book.end_running()
    book.finish(cup.id, "pr2")
    local.refresh()
    assert asked == ["PickAndPlace(Tea)"] and local.allows_now(tea)


def test_a_done_that_allows_a_leaf_spreads_the_period_under_way_at_once():
    clock = FakeClock(0.0)
    local = local_tree(CHAIN, clock=clock)
    local.begin()
    local.refresh(cycles=local.due_cycles())
    cup, tea = local.tree.leaves
    clock.advance(0.02)  # inside the next period
    local.claims.finish(cup.id, "baxter")
    assert local.stale
    local.refresh()
    assert tea.state.activation_level > 0.0 and not local.stale  # spread now, not at the period's end
    clock.advance(0.03)  # the period's end: nothing more to spread
    assert local.due_cycles() == 0
    assert local.rising()


def test_or_detours_weigh_a_branch_whole_and_are_worked_out_again_only_when_flags_change():
    calls = []
    work = {"Cup": 1.0, "Tea": 0.5, "Milk": 0.5}
    local = local_tree(EITHER, potential=lambda leaf: 1.0,
                       work=lambda leaf: calls.append(leaf.obj) or work[leaf.obj])
    local.refresh()
    cup, tea, milk = local.tree.leaves
    assert cup.state.activation_potential == pytest.approx(1.0)  # the cheaper branch (1.0 against 0.5 + 0.5)
    assert tea.state.activation_potential == pytest.approx(1.0)
    n = len(calls)
    local.refresh()
    assert len(calls) == n  # the flags did not change
    work["Cup"] = 3.0
    local.claims.on_claim("baxter", milk.id, 4, 1.0)
    local.refresh()
    assert len(calls) > n


def test_a_hypothetical_refresh_leaves_the_tree_and_its_caches_as_they_were():
    clock = FakeClock(0.0)
    local = local_tree(CHAIN, clock=clock)
    control = local_tree(CHAIN, clock=clock)
    for tree in (local, control):
        tree.begin()
        tree.refresh(cycles=tree.due_cycles())
    before = snapshot(local)
    cup = local.tree.leaves[0]
    with local.hypothetical():
        book = local.claims
        saved, book.done = book.done, {cup.id: "pr2"}
        local.refresh(cycles=30, free=True)
        assert local.tree.leaves[1].state.activation_level > 0.0  # the Tea, as if the Cup were done
        book.done = saved
    assert snapshot(local) == before and local.allowed == control.allowed and local.spread_at == control.spread_at
    clock.advance(0.05)
    for tree in (local, control):
        tree.refresh(cycles=tree.due_cycles())
    assert snapshot(local) == snapshot(control)  # and what follows is as if nothing had been asked
