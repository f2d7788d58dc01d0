"""The roster on its own: liveness, incarnations, another tree, forming, what a robot says of itself."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from robot_parts import Emitted, SentLink, on_the_wire

from multi_robot_task_tree.robot.claims import ClaimBook, ClaimIds
from multi_robot_task_tree.robot.clocks import FakeClock
from multi_robot_task_tree.robot.events import EventKind as K
from multi_robot_task_tree.robot.teammates import Roster
from multi_robot_task_tree.robot.tuning import ControllerParams
from multi_robot_task_tree.tree.loader import parse_task

TREE = parse_task({"name": "two", "root": {"AND": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}})
DIGEST = TREE.digest()


@dataclass
class Status:
    busy: bool = False
    complete: bool = False
    begun: bool = False


class Harness:
    def __init__(self, names=("pr2", "baxter", "nao"), **params):
        self.wall, self.link, self.emitted, self.gone = FakeClock(100.0), SentLink(), Emitted(), []
        self.status, self.claims, self.ids = Status(), ClaimBook("pr2", TREE), ClaimIds(7)
        self.stats = {"rejected_tree": 0}
        self.roster = Roster("pr2", list(names), link=self.link, params=ControllerParams(**params),
                             tree_digest=DIGEST, ids=self.ids, claims=self.claims, status=self.status,
                             emit=self.emitted, stats=self.stats, wall_clock=self.wall, on_gone=self.gone.append)

    def hear(self, sender: str, kind: str = "heartbeat", **fields) -> bool:
        msg = {"type": kind, "robot": sender, "tree": DIGEST, "incarnation": 1, "busy": False, "complete": False,
               "formed": False, **fields}
        return self.roster.admit(sender, msg)


def test_the_robot_itself_and_strangers_are_no_teammates():
    h = Harness()
    assert set(h.roster.members) == {"baxter", "nao"}
    assert not h.hear("youbot") and not h.roster.admit(None, {"type": "done"})


def test_a_teammate_silent_for_the_lease_is_presumed_gone_and_its_claims_void():
    h = Harness()
    lease = h.roster.params.lease_s
    h.hear("baxter")
    h.wall.advance(lease - 0.01)
    h.hear("nao")
    h.roster.check_liveness(h.wall())
    assert h.gone == [] and h.roster.live() == {"baxter", "nao"}
    h.wall.advance(0.02)
    h.roster.check_liveness(h.wall())
    assert h.gone == ["baxter"] and h.roster.live() == {"nao"}
    (gone,) = h.emitted.events
    assert gone[0] is K.PEER_GONE and gone[2] == "baxter" and gone[4].startswith("silent for 2.0")
    h.roster.check_liveness(h.wall())
    assert h.gone == ["baxter"]  # once


def test_a_teammate_that_knew_the_task_was_done_has_left():
    h = Harness(names=("pr2", "baxter"))
    h.hear("baxter", complete=True)
    h.roster.on_heartbeat("baxter", {"complete": True})
    assert h.roster.all_complete
    h.wall.advance(h.roster.params.lease_s + 0.1)
    h.roster.check_liveness(h.wall())
    assert h.emitted.events[-1][4] == "left, task complete" and h.gone == ["baxter"]


def test_with_on_silence_wait_a_silent_teammate_keeps_its_claims():
    h = Harness(on_silence="wait")
    h.wall.advance(60.0)
    h.roster.check_liveness(h.wall())
    assert h.gone == [] and h.roster.live() == {"baxter", "nao"}
    assert len(h.roster.deadlines()) == 2  # heartbeat and digest; no lease runs out


def test_a_new_incarnation_voids_what_the_old_process_held_and_the_first_one_does_not():
    h = Harness()
    h.hear("baxter", incarnation=5)
    assert h.gone == [] and h.emitted.events == []
    h.hear("baxter", "done", incarnation=None)  # a message without one changes nothing
    h.hear("baxter", incarnation=6)
    assert h.gone == ["baxter"]
    assert h.emitted.events == [(K.PEER_BACK, "", "baxter", 0, "restarted (incarnation 6)")]
    assert h.roster.members["baxter"].incarnation == 6


def test_a_teammate_heard_after_it_was_presumed_gone_is_back():
    h = Harness()
    h.wall.advance(10.0)
    h.roster.check_liveness(h.wall())
    assert h.roster.live() == set()
    h.hear("nao")
    assert h.roster.live() == {"nao"} and h.emitted.events[-1] == (K.PEER_BACK, "", "nao", 0, "heard again")


def test_a_teammate_on_another_tree_is_ignored_and_reported_once():
    h = Harness()
    assert not h.roster.admit("nao", {"type": "hello", "tree": "ab12", "incarnation": 1})
    assert not h.roster.admit("nao", {"type": "heartbeat", "tree": "ab12", "incarnation": 1})
    assert not h.roster.admit("nao", {"type": "claim", "node": "0.0", "claim": 1, "potential": 1.0})
    assert h.stats["rejected_tree"] == 1 and h.roster.live() == {"baxter"}
    assert h.emitted.events == [(K.PEER_GONE, "", "nao", 0, "runs a different task tree")]
    assert h.hear("nao", "hello")  # it restarted on our tree
    assert h.roster.live() == {"baxter", "nao"}


def test_formed_once_every_digest_is_in_and_the_team_once_every_teammate_says_so():
    h = Harness()
    h.roster.on_heartbeat("baxter", {"formed": True})
    assert h.link.of("hello") == [("baxter", h.roster.hello())]  # no digest from it yet: ask again
    h.roster.mark_synced("baxter")
    assert not h.roster.formed and not h.roster.synced
    h.roster.mark_synced("nao")
    assert h.roster.formed and h.roster.synced and not h.roster.team_formed
    h.roster.on_heartbeat("nao", {"formed": True})
    assert h.roster.team_formed and len(h.link.of("hello")) == 1
    h.roster.members["nao"].synced = False
    h.status.begun = True
    assert h.roster.formed  # a robot in the run says it is formed, whatever it lacks


def test_a_silent_teammates_missing_digest_does_not_hold_the_robot_back():
    h = Harness()
    h.roster.mark_synced("baxter")
    h.wall.advance(10.0)
    h.hear("baxter")
    h.roster.check_liveness(h.wall())
    assert h.roster.synced and not h.roster.formed  # takes work; but it never had nao's digest


def test_what_the_robot_says_of_itself_is_valid_on_the_wire():
    h = Harness()
    cup, tea = TREE.leaves
    h.claims.finish(tea.id, "baxter")
    h.claims.start_claim(cup, h.ids.next(), 1.0, set(), 0.0)
    h.status.busy = True
    heartbeat = on_the_wire(h.roster.heartbeat())
    assert (heartbeat["busy"], heartbeat["complete"], heartbeat["formed"], heartbeat["incarnation"]) == (
        True, False, False, 7)
    digest = on_the_wire(h.roster.digest())
    assert digest["done"] == [[tea.id, "baxter"]] and digest["held"] == [[cup.id, 7001]]
    assert digest["last_claim"] == 7001 and digest["tree"] == DIGEST
    assert on_the_wire(h.roster.hello()) == on_the_wire({"type": "hello", "tree": DIGEST, "incarnation": 7})


def test_heartbeats_and_digests_go_out_when_due_and_a_complete_robot_tells_whoever_is_still_at_work():
    h = Harness()
    p = h.roster.params
    h.roster.announce(h.wall())
    assert [m["type"] for _, m in h.link.sent] == ["heartbeat"]  # the digest is a period away
    h.wall.advance(p.digest_s)
    h.status.complete = True
    h.roster.on_heartbeat("nao", {"complete": True})
    h.link.sent.clear()
    h.roster.announce(h.wall())
    assert [(to, m["type"]) for to, m in h.link.sent] == [
        (None, "heartbeat"), ("baxter", "digest"), (None, "digest")]
    assert min(h.roster.deadlines()) == pytest.approx(h.wall() + p.heartbeat_s)


def test_form_team_says_it_is_formed_at_once_and_returns_when_the_team_is():
    h = Harness(names=("pr2", "baxter"))
    heard = []

    def listen(timeout_s: float) -> None:  # baxter's digest and its 'formed' arrive while pr2 listens
        heard.append(timeout_s)
        h.wall.advance(timeout_s)
        h.roster.mark_synced("baxter")
        if len(heard) > 1:
            h.roster.on_heartbeat("baxter", {"formed": True})

    assert h.roster.form_team(1.0, listen)
    said = [m["formed"] for _, m in h.link.of("heartbeat")]
    assert said and said[0] is True and len(heard) == 2


def test_form_team_gives_up_after_its_timeout():
    h = Harness(names=("pr2", "baxter"))
    assert not h.roster.form_team(0.1, lambda t: h.wall.advance(t))
    assert h.link.of("digest")  # it kept asking, by digest, as an unformed robot does
