"""Negotiation on its own (wired to its neighbours by a controller on a recording link): claims out, resent
and timed out; teammates' claims answered once each; answers addressed to others ignored."""

from __future__ import annotations

from robot_parts import Emitted, SentLink, on_the_wire

from multi_robot_task_tree.robot.clocks import FakeClock
from multi_robot_task_tree.robot.controller import Controller, ControllerParams
from multi_robot_task_tree.robot.events import EventKind as K
from multi_robot_task_tree.tree.loader import parse_task

TWO = {"name": "two", "root": {"AND": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}
CUP, TEA = "0.0", "0.1"


class Executor:
    def start(self, leaf, place):
        return None

    def poll(self):
        return None

    def gripper_position(self):
        return (0.0, 0.0, 0.8)


def robot(potentials=None, begin=True, **params) -> tuple[Controller, SentLink, Emitted, FakeClock]:
    link, emitted, wall, sim = SentLink(), Emitted(), FakeClock(100.0), FakeClock(0.0)
    potentials = potentials or {"Cup": 0.0, "Tea": 0.0}
    c = Controller("pr2", parse_task(TWO), ["pr2", "baxter", "nao"], link, Executor(),
                   potential=lambda leaf, g: potentials[leaf.obj], place_of=lambda leaf: (0.0, 0.0, 0.65),
                   params=ControllerParams(allocation="paper", **params), team_clock=sim, wall_clock=wall,
                   incarnation=3)
    c.on_event = lambda event: emitted(event.kind, node=event.node, peer=event.peer, claim=event.claim,
                                       reason=event.reason)
    for mate in ("baxter", "nao"):
        c.roster.mark_synced(mate)
    if begin:
        c.begin()
    link.sent.clear()
    return c, link, emitted, wall


def claim(node=CUP, number=5, potential=1.0, sender="baxter") -> tuple[str, dict]:
    return sender, {"type": "claim", "robot": sender, "node": node, "claim": number, "potential": potential}


def test_a_claim_goes_to_every_live_teammate_with_an_id_of_this_life():
    c, link, emitted, wall = robot({"Cup": 2.0, "Tea": 0.0})
    c.local.refresh(cycles=3)
    c.negotiation.try_claim(wall())
    ((to, msg),) = link.of("claim")
    assert to is None and on_the_wire(msg)["claim"] == 3001 and msg["node"] == CUP
    assert c.claims.own.waiting_for == {"baxter", "nao"} and c.stats["claims"] == 1
    assert emitted.events[-1] == (K.CLAIM, CUP, "", 3001, "")


def test_an_unanswered_claim_is_asked_again_of_those_that_did_not_answer_then_given_up():
    c, link, emitted, wall = robot({"Cup": 2.0, "Tea": 0.0})
    c.local.refresh(cycles=3)
    c.negotiation.try_claim(wall())
    c.handle([{"type": "grant", "robot": "baxter", "node": CUP, "claim": 3001, "to": "pr2"}])
    wall.advance(c.params.claim_resend_s + 1e-6)
    link.sent.clear()
    c.negotiation.follow_up(wall())
    assert [to for to, _ in link.of("claim")] == ["nao"]
    assert c.negotiation.deadlines() == [wall() + c.params.claim_resend_s, 100.0 + c.params.claim_timeout_s]
    wall.advance(c.params.claim_timeout_s)
    c.negotiation.follow_up(wall())
    assert c.claims.own is None and c.stats["timeouts"] == 1 and c.stats["lost"] == 1
    assert link.of("release")[-1][1] == {"type": "release", "node": CUP, "claim": 3001}
    assert emitted.events[-1] == (K.LOST, CUP, "", 3001, "timed out")
    assert c.leaves[CUP].state.activation_level == 0.0  # cooled: look elsewhere for a while
    assert c.negotiation.deadlines() == []


def test_a_claim_is_granted_once_on_record_however_often_it_is_resent():
    c, link, emitted, _ = robot()
    for _ in range(3):
        c.handle([claim()[1]])
    assert [to for to, _ in link.of("grant")] == ["baxter"] * 3
    assert [e[0] for e in emitted.events].count(K.GRANT) == 1 and c.claims.holder_of(CUP) == "baxter"


def test_a_claim_on_a_done_leaf_is_denied_once_on_record_and_answered_every_time():
    c, link, emitted, _ = robot()
    c.claims.finish(CUP, "nao")
    c.handle([claim()[1], claim()[1]])
    assert [m["reason"] for _, m in link.of("deny")] == [f"{CUP} done by nao"] * 2
    assert [e for e in emitted.events if e[0] is K.DENY] == [(K.DENY, CUP, "baxter", 5, f"{CUP} done by nao")]


def test_a_free_robot_that_outranks_the_claimant_denies_it_as_closer_and_claims_the_step():
    c, link, emitted, _ = robot({"Cup": 5.0, "Tea": 0.0})
    c.local.refresh(cycles=3)
    c.handle([claim(potential=1.0)[1]])
    assert link.of("deny")[0][1]["reason"] == "pr2 is free and closer" and c.stats["closer"] == 1
    assert c.claims.own is not None and c.claims.own.node == CUP


def test_claims_that_come_while_formed_and_about_to_begin_are_answered_when_it_begins():
    c, link, emitted, _ = robot(begin=False)
    c.handle([claim(number=5)[1], claim(node=TEA, number=6)[1]])
    c.handle([{"type": "release", "robot": "baxter", "node": TEA, "claim": 6}])  # one given up meanwhile
    assert link.sent == []
    c.begin()
    assert [(to, m["claim"]) for to, m in link.of("grant")] == [("baxter", 5)]


def test_answers_addressed_to_another_robot_change_nothing():
    c, link, emitted, wall = robot({"Cup": 2.0, "Tea": 0.0})
    c.local.refresh(cycles=3)
    c.negotiation.try_claim(wall())
    for kind in ("grant", "deny"):
        c.handle([{"type": kind, "robot": "baxter", "node": CUP, "claim": 3001, "to": "nao", "reason": "x"}
                  if kind == "deny" else {"type": kind, "robot": "baxter", "node": CUP, "claim": 3001, "to": "nao"}])
    assert c.claims.own.waiting_for == {"baxter", "nao"}
    c.handle([{"type": "deny", "robot": "nao", "node": CUP, "claim": 3001, "to": "pr2", "reason": "mine"}])
    assert c.claims.own is None and emitted.events[-1] == (K.LOST, CUP, "", 3001, "denied by nao: mine")
