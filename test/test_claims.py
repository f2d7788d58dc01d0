"""The claim rule (robot/claims.py): conflicts, answers, and the same-loop race."""

import itertools
import random

from multi_robot_task_tree.robot.claims import (
    ClaimBook,
    ClaimEvents,
    ClaimIds,
    Priority,
    claim_id,
    conflict_sets,
)
from multi_robot_task_tree.tree.goals import And, Or, Then
from multi_robot_task_tree.tree.nodes import Behaviour, TaskTree


def leaf(obj):
    return Behaviour("PickAndPlace", obj)


def sandwich():
    return TaskTree("s", Then([leaf("Left_Bread"), Or([leaf("Meat"), And([leaf("Lettuce"), leaf("Tomato")])]),
                               leaf("Right_Bread")]))


def ids(tree, *objs):
    return {tree.by_label[f"PickAndPlace({o})"].id for o in objs}


def test_conflicts_are_self_and_other_or_branches():
    tree = sandwich()
    c = conflict_sets(tree)
    meat, lettuce = (tree.by_label[f"PickAndPlace({o})"].id for o in ("Meat", "Lettuce"))
    assert c[meat] == ids(tree, "Meat", "Lettuce", "Tomato")
    assert c[lettuce] == ids(tree, "Lettuce", "Meat")  # Tomato is in the same branch: no conflict
    assert c[tree.by_label["PickAndPlace(Left_Bread)"].id] == ids(tree, "Left_Bread")


def test_claim_ids_are_unique_per_life_and_a_later_life_issues_larger_ones():
    assert claim_id(1712345678901, 1) == 1712345678901001
    ids = ClaimIds(1712345678901)
    assert ids.last == claim_id(1712345678901, 0)  # what a digest says before the first claim
    assert [ids.next(), ids.next()] == [claim_id(1712345678901, 1), claim_id(1712345678901, 2)]
    assert ids.last == claim_id(1712345678901, 2)
    assert ClaimIds(1712345678902).next() > ids.last  # a restart a millisecond later


def test_priority_is_potential_then_smaller_name():
    assert Priority.of(2.0, "zed") > Priority.of(1.0, "abe")
    assert Priority.of(1.0, "abe") > Priority.of(1.0, "zed")
    assert Priority.of(1.0, "pr2") > Priority.of(1.0, "pr2b")  # a prefix sorts first
    names = ["a", "ab", "b", "baxter", "pr2"]
    ranked = sorted(names, key=lambda n: Priority.of(1.0, n), reverse=True)
    assert ranked == sorted(names)


def test_grant_records_hold_and_blocks_own_claims():
    tree = sandwich()
    book = ClaimBook("pr2", tree)
    meat = tree.by_label["PickAndPlace(Meat)"]
    answer, _ = book.on_claim("baxter", meat.id, 7, 1.0)
    assert answer.kind == "grant"
    assert book.blocked(meat.id) and book.blocked(tree.by_label["PickAndPlace(Lettuce)"].id)
    assert book.blocked(tree.by_label["PickAndPlace(Tomato)"].id)  # the AND branch conflicts with Meat
    book.on_release("baxter", 7)
    assert book.blocked(meat.id) is None


def test_done_leaf_is_denied_and_blocks_for_good():
    tree = sandwich()
    book = ClaimBook("pr2", tree)
    bread = tree.by_label["PickAndPlace(Left_Bread)"]
    book.on_done("baxter", bread.id)
    answer, _ = book.on_claim("nao", bread.id, 3, 9.0)
    assert answer.kind == "deny" and "done by baxter" in answer.reason
    assert "done" in book.blocked(bread.id)


def test_running_robot_denies_any_conflicting_claim():
    tree = sandwich()
    book = ClaimBook("pr2", tree)
    meat, lettuce = tree.by_label["PickAndPlace(Meat)"], tree.by_label["PickAndPlace(Lettuce)"]
    own = book.start_claim(meat, 1, 0.1, set(), now=0.0)
    assert own.won
    book.begin_running()
    answer, _ = book.on_claim("baxter", lettuce.id, 5, 100.0)  # higher potential does not matter now
    assert answer.kind == "deny" and "running" in answer.reason


def test_a_won_reservation_is_held_like_a_running_leaf():
    """Next to the leaf it runs, a robot may hold one more claim: a reservation, won before it can
    start. Teammates are denied both; its own next claim may not rival the running leaf."""
    tree = sandwich()
    book = ClaimBook("pr2", tree)
    meat, lettuce = tree.by_label["PickAndPlace(Meat)"], tree.by_label["PickAndPlace(Lettuce)"]
    bread = tree.by_label["PickAndPlace(Left_Bread)"]
    book.start_claim(bread, 1, 0.1, {"baxter"}, now=0.0)
    assert book.on_grant("baxter", 1).won is not None
    book.begin_running()
    assert book.own is None and book.running.node == bread.id
    assert book.blocked(bread.id) == f"{bread.id} running here"
    book.start_claim(meat, 2, 0.1, {"baxter"}, now=0.1, after=(bread.id,))
    assert book.on_grant("baxter", 2).won is not None
    assert book.holder_of(meat.id) == "pr2" and book.holder_of(bread.id) == "pr2"
    for node, why in ((meat.id, "reserved by pr2"), (lettuce.id, "reserved by pr2"), (bread.id, "running on pr2")):
        answer, events = book.on_claim("baxter", node, 7, 100.0)
        assert answer.kind == "deny" and why in answer.reason and events.lost is None
    assert [c.node for c in book.mine()] == [bread.id, meat.id]
    book.end_running()
    assert book.begin_running().node == meat.id and book.own is None


def test_pending_claim_outbids_lower_and_yields_to_higher():
    tree = sandwich()
    meat = tree.by_label["PickAndPlace(Meat)"]
    book = ClaimBook("pr2", tree)
    book.start_claim(meat, 1, 2.0, {"baxter"}, now=0.0)
    answer, events = book.on_claim("baxter", meat.id, 9, 1.0)
    assert answer.kind == "deny" and events.lost is None and book.own is not None
    answer, events = book.on_claim("baxter", meat.id, 10, 3.0)
    assert answer.kind == "grant" and events.lost is not None and book.own is None


def test_late_and_duplicate_answers_are_ignored():
    tree = sandwich()
    bread = tree.by_label["PickAndPlace(Left_Bread)"]
    book = ClaimBook("pr2", tree)
    book.start_claim(bread, 1, 1.0, {"baxter", "nao"}, now=0.0)
    assert book.on_grant("baxter", 99).won is None  # answer to another claim
    assert book.on_grant("baxter", 1).won is None
    assert book.on_grant("baxter", 1).won is None  # duplicate
    assert book.on_grant("nao", 1).won is book.own and book.own.won
    assert book.on_deny("nao", 1, "late").lost is None  # a won claim is not lost by a late deny


def test_digest_ends_only_holds_older_than_it():
    tree = sandwich()
    bread = tree.by_label["PickAndPlace(Left_Bread)"]
    book = ClaimBook("pr2", tree)
    book.on_claim("baxter", bread.id, 5, 1.0)
    book.on_digest("baxter", held=set(), last_claim=4)  # sent before claim 5: must not end it
    assert book.blocked(bread.id)
    book.on_digest("baxter", held=set(), last_claim=5)
    assert book.blocked(bread.id) is None


def test_peer_gone_releases_its_holds_and_stops_waiting_for_it():
    tree = sandwich()
    bread, meat = tree.by_label["PickAndPlace(Left_Bread)"], tree.by_label["PickAndPlace(Meat)"]
    book = ClaimBook("pr2", tree)
    book.on_claim("baxter", meat.id, 5, 1.0)
    book.start_claim(bread, 1, 1.0, {"baxter"}, now=0.0)
    events = book.peer_gone("baxter")
    assert events.won is book.own and book.blocked(meat.id) is None


def deliver_all(books, outbox, rng):
    """Deliver queued messages in a random order until quiet; returns the robots that won."""
    winners = []
    while outbox:
        msg = outbox.pop(rng.randrange(len(outbox)))
        kind, sender, to, node, claim, potential = msg
        book = books[to]
        events = ClaimEvents()
        if kind == "claim":
            answer, events = book.on_claim(sender, node, claim, potential)
            outbox.append((answer.kind, to, sender, node, claim, None))
        elif kind == "grant":
            events = book.on_grant(sender, claim)
        elif kind == "deny":
            events = book.on_deny(sender, claim, "")
        if events.lost is not None:
            for other in books:
                if other != to:
                    outbox.append(("release", to, other, events.lost.node, events.lost.claim, None))
        if kind == "release":
            book.on_release(sender, claim)
        if events.won is not None:
            winners.append(to)
    return winners


def test_every_robot_claiming_in_the_same_loop_exactly_one_wins_in_any_delivery_order():
    tree = sandwich()
    leaves = [tree.by_label[f"PickAndPlace({o})"] for o in ("Meat", "Lettuce", "Tomato")]
    for n_robots, seed in itertools.product((2, 3, 5), range(60)):
        rng = random.Random(seed)
        names = [f"r{i}" for i in range(n_robots)]
        books = {n: ClaimBook(n, tree) for n in names}
        outbox = []
        for i, name in enumerate(names):
            target = leaves[rng.randrange(len(leaves))]  # OR alternatives conflict with each other
            potential = rng.choice([1.0, 2.0])  # ties on purpose
            books[name].start_claim(target, 100 + i, potential, set(names) - {name}, now=0.0)
            for other in names:
                if other != name:
                    outbox.append(("claim", name, other, target.id, 100 + i, potential))
        winners = deliver_all(books, outbox, rng)
        assert len(winners) == len(set(winners))
        won = [(n, books[n].own.node) for n in winners]
        assert len(won) <= 1 or all(
            a[1] not in books[a[0]].conflicts[b[1]] for a, b in itertools.combinations(won, 2))
        # The highest-priority claim is never denied on priority: someone wins.
        assert winners, f"nobody won with {n_robots} robots, seed {seed}"
