"""The controller on a fake link and fake clocks: leases, silence policies, attempts, digests, claims.

Deterministic: no processes, no sockets, no sleeps. A :class:`FakeNet` carries messages between
controllers only when the test delivers them (and drops what the test says is lost); the wall clock
and the team clock move only when the test advances them.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from multi_robot_task_tree.behaviours.base import BehaviourResult
from multi_robot_task_tree.defaults import RUN
from multi_robot_task_tree.peers import wire
from multi_robot_task_tree.robot import allocation
from multi_robot_task_tree.robot.clocks import FakeClock
from multi_robot_task_tree.robot.controller import STATES_PER_MESSAGE, Controller, ControllerParams
from multi_robot_task_tree.robot.events import Event, EventKind
from multi_robot_task_tree.robot.local_tree import LocalTree
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.loader import parse_task
from multi_robot_task_tree.tree.nodes import NodeState

K = EventKind
ONE_CUP = {"name": "one", "root": {"AND": ["PickAndPlace(Cup)"]}}
TWO = {"name": "two", "root": {"AND": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}
CHAIN = {"name": "chain", "root": {"THEN": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}
EITHER = {"name": "either", "root": {"OR": ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]}}


class FakeNet:
    """Messages between robots, delivered when the test says; ``lose`` decides which are dropped."""

    def __init__(self) -> None:
        self.queues: dict[str, list[dict]] = {}
        self.sent: list[tuple[str, str, dict]] = []  # (sender, receiver, message), everything ever sent
        self.lose: Callable[[str, str, dict], bool] = lambda sender, to, msg: False
        self.up: dict[str, bool] = {}

    def link(self, robot: str, team: list[str]) -> FakeLink:
        self.queues[robot] = []
        self.up[robot] = True
        return FakeLink(self, robot, [r for r in team if r != robot])

    def carry(self, sender: str, to: str, msg: dict) -> None:
        full = {**msg, "robot": sender}
        self.sent.append((sender, to, full))
        if self.up.get(sender) and self.up.get(to) and not self.lose(sender, to, full):
            self.queues[to].append(full)


class FakeLink:
    def __init__(self, net: FakeNet, robot: str, peers: list[str]):
        self.net, self.robot, self.peers = net, robot, peers

    def send(self, msg: dict, to: str | None = None) -> None:
        for peer in ([to] if to is not None else self.peers):
            self.net.carry(self.robot, peer, msg)

    def poll(self, timeout_s: float = 0.0) -> list[dict]:
        out, self.net.queues[self.robot] = self.net.queues[self.robot], []
        return out


class FakeExecutor:
    """A behaviour that ends when the test says so, with the result the test chooses."""

    def __init__(self, gripper=(0.0, 0.0, 0.8)):
        self.gripper = gripper
        self.started: list[str] = []
        self.result: BehaviourResult | None = None
        self.running = False
        self.refuse: list[str] = []  # reasons for the next starts the world refuses on the spot

    def start(self, leaf, place) -> str | None:
        assert not self.running
        if self.refuse:
            return self.refuse.pop(0)
        self.started.append(leaf.label)
        self.running, self.result = True, None
        return None

    def poll(self) -> BehaviourResult | None:
        if self.running and self.result is not None:
            self.running = False
            return self.result
        return None

    def finish(self, success: bool = True, reason: str = "") -> None:
        self.result = BehaviourResult(success, reason)

    def gripper_position(self):
        return self.gripper


class Team:
    """Robots on one fake net, one wall clock, one team clock; ``executor(team, robot)`` makes each robot's
    behaviour executor (default a :class:`FakeExecutor`), ``world`` is the one every robot asks."""

    def __init__(self, task: dict, potentials: dict[str, dict[str, float]], *,
                 executor: Callable[[Team, str], FakeExecutor] | None = None, world=None, **params):
        self.make_executor = executor or (lambda team, name: FakeExecutor())
        self.world = world
        self.net = FakeNet()
        self.wall = FakeClock(100.0)
        self.sim = FakeClock(0.0)
        self.events: dict[str, list[Event]] = {}
        self.executors: dict[str, FakeExecutor] = {}
        self.robots: dict[str, Controller] = {}
        self.potentials = potentials  # the robots read these: a test may change them on the way
        names = list(potentials)
        for name in names:
            self.add(name, task, potentials[name], names, **params)

    def add(self, name: str, task: dict, potential: dict[str, float], names: list[str], incarnation: int = 1,
            **params) -> Controller:
        tree = parse_task(task)
        executor = self.make_executor(self, name)
        events: list[Event] = []
        controller = Controller(
            name, tree, names, self.net.link(name, names), executor,
            potential=lambda leaf, gripper, p=potential: p.get(leaf.obj, 0.0),
            place_of=lambda leaf: (0.0, 0.0, 0.65), params=ControllerParams(**{"allocation": "paper", **params}), world=self.world,
            on_event=events.append, team_clock=self.sim, wall_clock=self.wall, incarnation=incarnation)
        self.robots[name], self.executors[name], self.events[name] = controller, executor, events
        return controller

    def deliver(self) -> None:
        """Hand every queued message to its robot, until nothing more is said."""
        for _ in range(100):
            if not any(self.net.queues.values()):
                return
            for name, robot in self.robots.items():
                if self.net.up[name]:
                    robot.handle(robot.link.poll())
        raise AssertionError("the robots kept talking")

    def cycle(self, n: int = 1, wall_s: float = 0.05, sim_s: float = 0.05, only: list[str] | None = None) -> None:
        """``n`` cycles: every (live, or listed) robot steps, then messages are delivered; clocks advance."""
        for _ in range(n):
            for name, robot in self.robots.items():
                if (only is None or name in only) and self.net.up[name]:
                    robot.step()
            self.deliver()
            self.wall.advance(wall_s)
            self.sim.advance(sim_s)

    def start(self) -> None:
        """Form the team: hellos and digests, then BEGIN on every robot."""
        self.deliver()
        for robot in self.robots.values():
            robot.keep_alive()
        self.deliver()
        assert all(m.synced for r in self.robots.values() for m in r.team.values()), "team did not form"
        for robot in self.robots.values():
            robot.begin()

    def kinds(self, name: str) -> list[EventKind]:
        return [e.kind for e in self.events[name]]

    def of(self, name: str, kind: EventKind) -> list[Event]:
        return [e for e in self.events[name] if e.kind is kind]

    def sent(self, kind: str, sender: str | None = None) -> list[dict]:
        return [m for s, _, m in self.net.sent if m["type"] == kind and (sender is None or s == sender)]


def run_until(team: Team, predicate: Callable[[], bool], cycles: int = 200, **kw) -> None:
    for _ in range(cycles):
        if predicate():
            return
        team.cycle(**kw)
    raise AssertionError("condition not reached")


@pytest.fixture(autouse=True)
def every_refresh_matches_a_whole_one(monkeypatch):
    """In every test here: the tree a refresh leaves is the one a whole derivation from the claim book
    gives (the controller sets the flags only of the leaves the book changed, and derives the goals
    only above them)."""
    refresh = LocalTree.refresh

    def checked(self: LocalTree, cycles: int = 0, *, free: bool = False) -> None:
        refresh(self, cycles, free=free)
        book = self.claims
        for leaf in self.tree.leaves:
            done_by, holder = book.done.get(leaf.id), book.holder_of(leaf.id)
            expected = (done_by is not None, holder is not None and done_by is None, done_by or holder or "")
            state = leaf.state
            assert (state.peer_done, state.peer_active, state.owner) == expected, (book.robot, leaf.label)
        goals = [(n.state.peer_done, n.state.peer_active, n.state.active, n.taken) for n in self.tree.nodes]
        activation.refresh_goals(self.tree)
        assert goals == [(n.state.peer_done, n.state.peer_active, n.state.active, n.taken) for n in self.tree.nodes]

    monkeypatch.setattr(LocalTree, "refresh", checked)


# --- the basics -----------------------------------------------------------------------------------
def test_the_longest_node_statuses_fit_one_states_message():
    """Paper traffic sends STATES_PER_MESSAGE statuses a message: with the longest ids, owners and numbers
    the wire allows, that many still fit its size limit."""
    state = NodeState(-1.2345678901234567e-300, -1.2345678901234567e-300, owner="r" * wire.MAX_ROBOT_CHARS)
    statuses = [wire.node_status(f"{i:0{wire.MAX_NODE_ID_CHARS}d}", state) for i in range(STATES_PER_MESSAGE)]
    common = {"v": wire.WIRE_VERSION, "robot": "r" * wire.MAX_ROBOT_CHARS, "seq": wire.MAX_INT, "time": -1e-300}
    assert len(wire.encode({**common, **wire.states(statuses)})) <= wire.MAX_MESSAGE_BYTES


def test_every_message_type_has_one_handler_and_every_handler_a_type(monkeypatch):
    pr2 = Team(ONE_CUP, {"pr2": {"Cup": 1.0}}).robots["pr2"]
    assert set(pr2.handlers) == set(wire.SCHEMA)
    monkeypatch.setitem(wire.SCHEMA, "point", {"at": wire.number})  # a type added without its handler
    with pytest.raises(RuntimeError, match=r"no handler for \['point'\], no message type for none"):
        Team(ONE_CUP, {"pr2": {"Cup": 1.0}})
    monkeypatch.delitem(wire.SCHEMA, "point")
    monkeypatch.delitem(wire.SCHEMA, "states")  # a type dropped, its handler left behind
    with pytest.raises(RuntimeError, match=r"no handler for none, no message type for \['states'\]"):
        Team(ONE_CUP, {"pr2": {"Cup": 1.0}})


def test_events_follow_a_step_from_claim_to_done_and_done_is_recorded_before_it_is_sent():
    team = Team(ONE_CUP, {"pr2": {"Cup": 2.0}, "baxter": {"Cup": 1.0}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    assert team.executors["baxter"].started == []
    sent_before = len(team.sent("done"))
    seen_at_done = []
    pr2, record = team.robots["pr2"], team.robots["pr2"].on_event

    def watching(event: Event) -> None:
        if event.kind is K.DONE:
            seen_at_done.append(len(team.sent("done")))
        record(event)

    pr2.on_event = watching
    team.executors["pr2"].finish()
    team.cycle()
    assert seen_at_done == [sent_before]  # DONE was emitted while the 'done' had not left yet
    assert len(team.sent("done", "pr2")) == 1
    kinds = team.kinds("pr2")
    assert kinds[:4] == [K.BEGIN, K.CLAIM, K.START, K.DONE]
    claim, start, done = (team.of("pr2", k)[0] for k in (K.CLAIM, K.START, K.DONE))
    assert claim.claim == start.claim == done.claim and done.label == "PickAndPlace(Cup)" and done.node == "0.0"
    assert team.of("baxter", K.GRANT)[0].peer == "pr2" and team.of("baxter", K.PEER_DONE)[0].peer == "pr2"
    run_until(team, lambda: all(r.finished for r in team.robots.values()))


def test_event_times_are_the_team_clock_not_the_wall():
    team = Team(ONE_CUP, {"pr2": {"Cup": 1.0}})
    team.sim.t = 42.0
    team.start()
    assert team.of("pr2", K.BEGIN)[0].time == 42.0
    run_until(team, lambda: team.executors["pr2"].running, sim_s=0.5)
    assert team.of("pr2", K.START)[0].time == team.sim.t - 0.5  # stamped in the cycle before the advance


def test_stopping_with_a_behaviour_under_way_is_interrupted_then_end():
    team = Team(ONE_CUP, {"pr2": {"Cup": 1.0}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    team.robots["pr2"].end("stopped")
    assert team.kinds("pr2")[-2:] == [K.INTERRUPTED, K.END]
    assert team.of("pr2", K.INTERRUPTED)[0].claim == team.of("pr2", K.START)[0].claim


# --- leases and silence -----------------------------------------------------------------------------
def take_cup_then_silence(on_silence: str) -> Team:
    # baxter cannot do the Tea yet (potential 0): it stays free, so what it does after the silence shows.
    team = Team(TWO, {"pr2": {"Cup": 2.0, "Tea": 0.1}, "baxter": {"Cup": 1.0, "Tea": 0.0}},
                on_silence=on_silence)
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    assert team.executors["pr2"].started == ["PickAndPlace(Cup)"]
    team.net.up["pr2"] = False  # pr2 dies (or is cut off) with the Cup under way
    return team


def test_lease_expiry_presumes_a_silent_teammate_gone_and_takes_over_its_step():
    team = take_cup_then_silence("takeover")
    baxter = team.robots["baxter"]
    lease = baxter.params.lease_s
    # The lease is wall time: a minute of simulated time inside it changes nothing...
    team.cycle(int(lease / 0.05) - 2, only=["baxter"], sim_s=60.0)
    assert baxter.team["pr2"].alive and team.of("baxter", K.PEER_GONE) == []
    assert baxter.claims.holder_of("0.0") == "pr2"
    # ...and it runs out with the simulated clock standing still.
    run_until(team, lambda: "PickAndPlace(Cup)" in team.executors["baxter"].started, only=["baxter"], sim_s=0.0)
    gone = team.of("baxter", K.PEER_GONE)
    assert [e.peer for e in gone] == ["pr2"] and "silent" in gone[0].reason
    assert team.of("baxter", K.START)[0].label == "PickAndPlace(Cup)"


def test_on_silence_wait_never_takes_over_and_never_claims_without_the_silent_grant():
    team = take_cup_then_silence("wait")
    baxter = team.robots["baxter"]
    team.potentials["baxter"]["Tea"] = 0.5  # now it could do the Tea, with pr2's grant
    team.cycle(int(10 * baxter.params.lease_s / 0.05), only=["baxter"])
    assert team.of("baxter", K.PEER_GONE) == []
    assert "PickAndPlace(Cup)" not in team.executors["baxter"].started
    # Its own claims on the other step go out, wait for pr2's grant, time out and are retried.
    lost = team.of("baxter", K.LOST)
    assert lost and all(e.label == "PickAndPlace(Tea)" and "timed out" in e.reason for e in lost)
    assert team.executors["baxter"].started == []


def test_a_teammate_heard_again_after_the_lease_is_back():
    team = take_cup_then_silence("takeover")
    run_until(team, lambda: team.of("baxter", K.PEER_GONE), only=["baxter"])
    team.net.up["pr2"] = True
    team.cycle(10)
    assert [e.peer for e in team.of("baxter", K.PEER_BACK)] == ["pr2"]


# --- attempts ---------------------------------------------------------------------------------------
def test_after_max_attempts_failures_the_robot_leaves_the_step_to_its_teammates():
    team = Team(ONE_CUP, {"pr2": {"Cup": 2.0}, "baxter": {"Cup": 1.0}}, max_attempts=2)
    team.start()
    for attempt in (1, 2):
        run_until(team, lambda: team.executors["pr2"].running)
        team.executors["pr2"].finish(False, f"dropped it ({attempt})")
        team.cycle()
    assert [e.reason for e in team.of("pr2", K.FAILED)] == ["dropped it (1)", "dropped it (2)"]
    run_until(team, lambda: team.executors["baxter"].running)
    assert team.executors["pr2"].started == ["PickAndPlace(Cup)"] * 2 and not team.executors["pr2"].running
    team.executors["baxter"].finish()
    run_until(team, lambda: all(r.finished for r in team.robots.values()))
    assert len(team.of("pr2", K.START)) == 2


def test_max_attempts_must_be_at_least_one():
    with pytest.raises(ValueError, match="max_attempts"):
        ControllerParams(max_attempts=0)


def test_what_a_run_chooses_defaults_to_the_run_defaults():
    params = ControllerParams()
    assert (params.loop_hz, params.traffic, params.on_silence, params.allocation) == (
        RUN.loop_hz, RUN.traffic, RUN.on_silence, RUN.allocation)


def test_a_controller_runs_the_allocator_it_is_given_and_builds_only_the_papers_rule_itself():
    tree = parse_task(ONE_CUP)
    net = FakeNet()

    def build(params: ControllerParams, allocator=None) -> Controller:
        return Controller("pr2", tree, ["pr2"], net.link("pr2", ["pr2"]), FakeExecutor(),
                          potential=lambda leaf, gripper: 1.0, place_of=lambda leaf: (0.0, 0.0, 0.65),
                          params=params, team_clock=FakeClock(), allocator=allocator)

    with pytest.raises(ValueError, match=r"'lookahead' needs its allocator, built from the team's model"):
        build(ControllerParams())  # the run's default rule, without the team's model
    assert isinstance(build(ControllerParams(allocation="paper")).allocator, allocation.NearestFirst)
    look_ahead = allocation.LookAhead("pr2", tree, allocation.KinematicSteps({"Cup": (0.0, 0.1, 0.65)},
                                      {"Cup": (0.2, 0.1, 0.65)}), {"pr2": (0.0, 0.0, 0.8)})
    assert build(ControllerParams(), look_ahead).allocator is look_ahead
    with pytest.raises(ValueError, match="'paper' asked for, but the allocator given is 'lookahead'"):
        build(ControllerParams(allocation="paper"), look_ahead)


# --- claims: resend, timeout, the 'closer' deny -------------------------------------------------------
def test_a_lost_grant_is_answered_again_on_resend_and_granted_only_once():
    team = Team(ONE_CUP, {"pr2": {"Cup": 2.0}, "baxter": {"Cup": 0.0}})
    team.start()
    dropped = []

    def lose_first_grant(sender, to, msg):
        if msg["type"] == "grant" and not dropped:
            dropped.append(msg)
            return True
        return False

    team.net.lose = lose_first_grant
    run_until(team, lambda: team.executors["pr2"].running)
    assert dropped, "the first grant should have been lost"
    claims = [m for m in team.sent("claim", "pr2")]
    assert len(claims) >= 2 and len({m["claim"] for m in claims}) == 1  # the same claim, sent again
    assert len(team.of("baxter", K.GRANT)) == 1 and len(team.sent("grant", "baxter")) >= 2
    assert team.of("pr2", K.LOST) == []


def test_an_unanswered_claim_times_out_is_released_and_is_retried():
    team = Team(ONE_CUP, {"pr2": {"Cup": 2.0}, "baxter": {"Cup": 0.0}})
    team.start()
    team.net.lose = lambda sender, to, msg: msg["type"] == "claim"  # baxter never hears the claim
    timeout = team.robots["pr2"].params.claim_timeout_s
    team.cycle(int(timeout / 0.05) + 3, only=["pr2"])
    lost = team.of("pr2", K.LOST)
    assert lost and lost[0].reason == "timed out"
    assert team.sent("release", "pr2")[0]["claim"] == lost[0].claim
    team.net.lose = lambda sender, to, msg: False
    run_until(team, lambda: team.executors["pr2"].running)
    assert team.of("pr2", K.CLAIM)[-1].claim != lost[0].claim  # a new claim won


def test_a_free_robot_that_ranks_higher_denies_a_claim_on_its_own_best_step_and_takes_it():
    team = Team(CHAIN, {"pr2": {"Cup": 5.0, "Tea": 5.0}, "baxter": {"Cup": 1.0, "Tea": 1.0}})
    team.start()
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    for _ in range(3):
        pr2.local.refresh(cycles=1)  # pr2's tree warms up (its Cup over the threshold), but it has not claimed yet
    baxter.step()  # baxter claims the Cup first: the claim waits in pr2's queue
    assert baxter.claims.own is not None and baxter.claims.own.node == "0.0"
    pr2.handle(pr2.link.poll())
    deny = team.of("pr2", K.DENY)
    assert deny and deny[0].peer == "baxter" and "free and closer" in deny[0].reason
    assert pr2.stats["closer"] == 1
    assert team.of("pr2", K.CLAIM)[-1].label == "PickAndPlace(Cup)"  # and claimed it at once
    team.deliver()
    run_until(team, lambda: team.executors["pr2"].running)
    assert team.executors["baxter"].started == []
    assert "denied by pr2" in team.of("baxter", K.LOST)[0].reason


def test_a_claim_that_follows_its_robots_done_in_one_batch_is_judged_with_that_done():
    """The claimant finishes a step and claims the next at once: the 'done' and the claim reach a free
    teammate together, and the teammate must judge the claim on the tree the 'done' leaves (the next
    step allowed, its activation spread), as the claimant did, not on the tree before it."""
    team = Team(CHAIN, {"pr2": {"Cup": 0.0, "Tea": 5.0}, "baxter": {"Cup": 1.0, "Tea": 1.0}})
    team.start()
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    run_until(team, lambda: team.executors["baxter"].running)
    team.cycle(n=3)
    pr2.step()  # pr2 has spread this period already: nothing is due when the batch comes
    team.executors["baxter"].finish()
    baxter.step()  # the Cup is done; the Tea, allowed now, is claimed in the same cycle
    tea = baxter.tree.by_label["PickAndPlace(Tea)"].id
    assert baxter.claims.own is not None and baxter.claims.own.node == tea
    assert [m["type"] for m in pr2.link.net.queues["pr2"]][-2:] == ["done", "claim"]
    pr2.handle(pr2.link.poll())  # no period of team time has passed since pr2's last spread
    deny = team.of("pr2", K.DENY)
    assert deny and deny[0].peer == "baxter" and "free and closer" in deny[0].reason
    team.deliver()
    run_until(team, lambda: team.executors["pr2"].running)
    assert team.executors["pr2"].started == ["PickAndPlace(Tea)"]


def test_a_claim_that_comes_before_the_robot_began_is_judged_when_it_begins():
    """Teammates begin milliseconds apart: one that is formed but has not begun answers a claim when it
    begins, on its own activation then, so which of two free robots takes a step (or an OR's branch)
    does not depend on which began first."""
    team = Team(EITHER, {"pr2": {"Cup": 1.0, "Tea": 0.0}, "baxter": {"Cup": 0.0, "Tea": 5.0}})
    team.deliver()
    for robot in team.robots.values():
        robot.keep_alive()
    team.deliver()
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    assert baxter.formed
    pr2.begin()
    for _ in range(5):
        if pr2.claims.own is not None:
            break
        pr2.step()
        team.sim.advance(0.05)
    assert pr2.claims.own is not None and pr2.claims.own.node == "0.0"  # pr2 claims the Cup
    baxter.handle(baxter.link.poll())
    assert team.of("baxter", K.GRANT) == [] and team.of("baxter", K.DENY) == []  # not answered yet
    baxter.begin()  # and now judged: baxter's Tea (another branch of the OR) outranks pr2's Cup
    deny = team.of("baxter", K.DENY)
    assert deny and deny[0].peer == "pr2" and "free and closer" in deny[0].reason
    team.deliver()
    run_until(team, lambda: team.executors["baxter"].running)
    assert team.executors["pr2"].started == []


# --- digests ----------------------------------------------------------------------------------------
def test_a_free_robot_that_ranks_higher_denies_a_claim_on_a_rival_or_branch_and_takes_its_own():
    """Which branch of an OR the team takes is the claims' priorities' choice, not whose claim left first."""
    team = Team(EITHER, {"pr2": {"Cup": 5.0, "Tea": 0.0}, "baxter": {"Cup": 0.0, "Tea": 1.0}})
    team.start()
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    baxter.step()  # baxter claims the Tea first; pr2 has not cycled yet this period
    assert baxter.claims.own is not None and baxter.claims.own.node == "0.1"
    pr2.handle(pr2.link.poll())  # pr2 brings its activation up to the clock, and its Cup outranks the Tea
    deny = team.of("pr2", K.DENY)
    assert deny and deny[0].peer == "baxter" and "free and closer" in deny[0].reason
    assert team.of("pr2", K.CLAIM)[-1].label == "PickAndPlace(Cup)"
    team.deliver()
    run_until(team, lambda: team.executors["pr2"].running)
    assert team.executors["baxter"].started == []
    assert pr2.stats["closer"] == 1


def test_a_robot_that_ranks_lower_grants_a_claim_on_a_rival_or_branch():
    team = Team(EITHER, {"pr2": {"Cup": 1.0, "Tea": 0.0}, "baxter": {"Cup": 0.0, "Tea": 5.0}})
    team.start()
    baxter, pr2 = team.robots["baxter"], team.robots["pr2"]
    baxter.step()
    pr2.handle(pr2.link.poll())
    assert team.of("pr2", K.DENY) == [] and len(team.of("pr2", K.GRANT)) == 1
    team.deliver()
    run_until(team, lambda: team.executors["baxter"].running)
    assert team.executors["pr2"].started == []


def test_a_lost_done_is_repaired_by_the_next_digest():
    team = Team(TWO, {"pr2": {"Cup": 2.0, "Tea": 0.0}, "baxter": {"Cup": 0.0, "Tea": 0.0}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    team.net.lose = lambda sender, to, msg: msg["type"] == "done"
    team.executors["pr2"].finish()
    team.cycle()
    baxter = team.robots["baxter"]
    cup = baxter.tree.by_label["PickAndPlace(Cup)"].id
    assert cup not in baxter.claims.done and baxter.claims.holder_of(cup) == "pr2"  # still held, as far as it knows
    team.net.lose = lambda sender, to, msg: False
    run_until(team, lambda: cup in baxter.claims.done)
    assert team.of("baxter", K.PEER_DONE)[0].label == "PickAndPlace(Cup)"
    assert baxter.claims.holder_of(cup) is None


# --- restarts ---------------------------------------------------------------------------------------
def test_a_restarted_teammate_voids_what_its_old_process_held():
    team = Team(TWO, {"pr2": {"Cup": 2.0, "Tea": 0.1}, "baxter": {"Cup": 1.0, "Tea": 0.5}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    baxter = team.robots["baxter"]
    cup = baxter.tree.by_label["PickAndPlace(Cup)"].id
    assert baxter.claims.holder_of(cup) == "pr2"
    # pr2's process dies and a new one starts (new incarnation), well inside the lease.
    team.add("pr2", TWO, {"Cup": 2.0, "Tea": 0.1}, ["pr2", "baxter"], incarnation=2)
    team.deliver()
    back = team.of("baxter", K.PEER_BACK)
    assert back and "restarted" in back[0].reason and team.of("baxter", K.PEER_GONE) == []
    assert baxter.claims.holder_of(cup) is None  # the old process's claim is void


def test_a_robot_synced_first_waits_for_every_teammate_to_say_it_is_synced_too():
    """Processes come up at different times: one that has every digest must not begin (and claim)
    while a teammate still waits for one (its grants would come late). Heartbeats say who is formed."""
    team = Team(TWO, {"pr2": {"Cup": 2.0}, "baxter": {"Cup": 1.0}, "nao": {"Cup": 0.5}})
    team.net.lose = lambda sender, to, msg: sender == "baxter" and to == "nao" and msg["type"] == "digest"
    pr2, baxter, nao = (team.robots[n] for n in ("pr2", "baxter", "nao"))

    def round_of_heartbeats() -> None:
        team.wall.advance(0.3)
        for robot in team.robots.values():
            robot.keep_alive()
        team.deliver()

    team.deliver()
    round_of_heartbeats()
    assert pr2.formed and baxter.formed and not nao.formed  # nao lacks baxter's digest
    assert not pr2.team_formed and not baxter.team_formed and not nao.team_formed
    assert [m["formed"] for s, to, m in team.net.sent if s == "nao" and m["type"] == "heartbeat"][-1] is False
    team.net.lose = lambda sender, to, msg: False
    round_of_heartbeats()  # nao asks baxter again (its heartbeat showed it unsynced) and gets the digest
    round_of_heartbeats()  # and says so
    assert all(robot.team_formed for robot in team.robots.values())


def test_the_last_robot_to_form_says_so_as_it_leaves_form_team():
    """The rest of the team waits for its word: left to the next regular heartbeat (a quarter second
    away), every teammate would begin that much later than it."""
    team = Team(TWO, {"pr2": {"Cup": 2.0}, "baxter": {"Cup": 1.0}})
    team.net.lose = lambda sender, to, msg: sender == "baxter" and to == "pr2" and msg["type"] == "digest"
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    team.deliver()
    team.wall.advance(0.3)
    for robot in (baxter, pr2):  # baxter says it is formed; pr2, without baxter's digest, asks for it again
        robot.keep_alive()
    team.deliver()
    assert baxter.formed and not pr2.formed and pr2.team["baxter"].formed
    team.net.lose = lambda sender, to, msg: False
    hello = next(m for s, to, m in reversed(team.net.sent) if s == "pr2" and to == "baxter" and m["type"] == "hello")
    baxter.handle([hello])  # the digest is on its way; no time passes, so no heartbeat is due
    sent_before = len(team.net.sent)
    assert pr2.form_team(timeout_s=1.0)
    said = [m for s, _, m in team.net.sent[sent_before:] if s == "pr2" and m["type"] == "heartbeat"]
    assert said and said[-1]["formed"] is True
    team.deliver()
    assert baxter.team_formed


def test_a_restarted_robot_rejoins_on_its_teammates_next_heartbeat():
    team = Team(TWO, {"pr2": {"Cup": 2.0, "Tea": 0.1}, "baxter": {"Cup": 1.0, "Tea": 0.5}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    new = team.add("pr2", TWO, {"Cup": 2.0, "Tea": 0.1}, ["pr2", "baxter"], incarnation=2)
    team.deliver()
    assert new.formed and not new.team_formed  # baxter's digest is in; that baxter is formed, not yet
    team.cycle(n=6)  # 0.3 s: baxter, in the run, says in its heartbeat that it is formed
    assert new.team_formed


def test_a_robot_restarted_with_its_journal_keeps_its_done_steps_done():
    team = Team(TWO, {"pr2": {"Cup": 2.0, "Tea": 1.0}})
    team.robots["pr2"].remember_done({"PickAndPlace(Cup)"})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    assert team.executors["pr2"].started == ["PickAndPlace(Tea)"]


def test_a_teammate_on_another_tree_is_ignored_and_reported_once():
    team = Team(ONE_CUP, {})
    pr2 = team.add("pr2", ONE_CUP, {"Cup": 1.0}, ["pr2", "nao"])
    team.add("nao", TWO, {"Cup": 1.0}, ["pr2", "nao"])
    team.deliver()
    for _ in range(3):
        team.robots["nao"].keep_alive()
        team.wall.advance(1.0)
        team.deliver()
    assert pr2.stats["rejected_tree"] == 1
    assert [(e.kind, e.peer) for e in team.events["pr2"]] == [(K.PEER_GONE, "nao")]
    assert not pr2.team["nao"].alive and not pr2.team["nao"].synced


# --- the two clocks -------------------------------------------------------------------------------
@pytest.mark.parametrize("sim_per_step", [0.025, 0.15, 0.4])
def test_activation_moves_per_period_of_team_time_however_the_loop_is_paced(sim_per_step):
    """A loop stepped twice per period, or one that fell behind, has the curves of one on time."""
    def levels_after(step_s: float, until: float = 2.4) -> dict[str, float]:
        team = Team(CHAIN, {"pr2": {"Cup": 0.0, "Tea": 0.0}}, loop_hz=20.0)  # nothing to take: pure spreading
        team.start()
        while team.sim.t <= until + 1e-9:  # the last step at ``until`` itself, whatever the pace
            team.cycle(sim_s=step_s)
        return {n.id: n.state.activation_level for n in team.robots["pr2"].tree.nodes}

    on_time, paced = levels_after(0.05), levels_after(sim_per_step)
    assert on_time["0.0"] > 1.0
    assert paced == pytest.approx(on_time, rel=1e-9)


# --- the loop sleeps until the next message or deadline ------------------------------------------------
class TimedExecutor(FakeExecutor):
    """A behaviour of a known length on the team clock, which says when it ends (``ends_at``)."""

    def __init__(self, clock: FakeClock, length_s: float):
        super().__init__()
        self.clock, self.length_s, self.end = clock, length_s, None

    def start(self, leaf, place) -> None:
        super().start(leaf, place)
        self.end = self.clock.now() + self.length_s

    def ends_at(self):
        return self.end if self.running else None

    def poll(self):
        if self.running and self.clock.now() >= self.end - 1e-12:
            self.finish()
        return super().poll()


class SleepingLink(FakeLink):
    """poll(timeout) with nothing queued 'sleeps': both fake clocks move on by the timeout."""

    def __init__(self, net, robot, peers, clocks):
        super().__init__(net, robot, peers)
        self.clocks, self.sleeps = clocks, []

    def poll(self, timeout_s: float = 0.0) -> list[dict]:
        if not self.net.queues[self.robot] and timeout_s > 0:
            self.sleeps.append(timeout_s)
            for clock in self.clocks:
                clock.advance(timeout_s)
        return super().poll(timeout_s)


def test_a_busy_robot_sleeps_until_its_behaviour_ends_and_decides_at_that_moment():
    net, wall, sim = FakeNet(), FakeClock(100.0), FakeClock(0.0)
    net.queues["pr2"], net.up["pr2"] = [], True
    link = SleepingLink(net, "pr2", [], [wall, sim])
    executor = TimedExecutor(sim, length_s=2.0 + 0.4 / 200)  # it ends between two ticks
    events: list[Event] = []
    controller = Controller("pr2", parse_task(CHAIN), ["pr2"], link, executor,
                            potential=lambda leaf, gripper: 1.0, place_of=lambda leaf: (0.0, 0.0, 0.65),
                            params=ControllerParams(loop_hz=200.0, allocation="paper"), on_event=events.append,
                            team_clock=sim, wall_clock=wall)
    controller.run(lambda: sim.now() > 6.0)
    done = [e for e in events if e.kind is K.DONE]
    starts = [e for e in events if e.kind is K.START]
    assert [e.label for e in done] == ["PickAndPlace(Cup)", "PickAndPlace(Tea)"]
    assert done[0].time == pytest.approx(starts[0].time + 2.0 + 0.4 / 200, abs=1e-9)  # woken at the end, not a tick later
    # The next step, which the first one's end allowed, starts at that same moment: the period under way
    # is spread at once (not at its end), and one spread takes it over the threshold.
    assert starts[1].time == pytest.approx(done[0].time, abs=1e-9)
    # 6 s at 200 Hz would be 1,200 cycles; sleeping, it is the heartbeats (4/s), digests (1/s) and the
    # few cycles in which a leaf's level rose to the threshold.
    assert controller.cycle < 60, controller.cycle
    assert controller.stats["late_ticks"] == 0


# --- the world decides what the messages cannot ------------------------------------------------------
class Answer:
    def __init__(self, ok: bool, reason: str = ""):
        self.ok, self.reason = ok, reason

    def __bool__(self) -> bool:
        return self.ok


class FakeWorld:
    """Where each object is: 'table', 'held by <robot>' or 'place'; PickAndPlace's precondition and effect."""

    def __init__(self, objects):
        self.where = {obj: "table" for obj in objects}

    def may_start(self, leaf):
        where = self.where[leaf.obj]
        return Answer(where == "table", f"{leaf.obj} is {where}")

    def is_done(self, leaf):
        where = self.where[leaf.obj]
        return Answer(where == "place", f"{leaf.obj} is {where}")

    def under_way(self, leaf):
        where = self.where[leaf.obj]
        return Answer(where.startswith("held by"), f"{leaf.obj} is {where}")


class WorldExecutor(FakeExecutor):
    """A behaviour that moves its object in the fake world: held while it runs, at its place when done."""

    def __init__(self, world: FakeWorld, robot: str):
        super().__init__()
        self.world, self.robot = world, robot

    def start(self, leaf, place) -> None:
        super().start(leaf, place)
        self.obj = leaf.obj
        self.world.where[leaf.obj] = f"held by {self.robot}"

    def finish(self, success: bool = True, reason: str = "") -> None:
        self.world.where[self.obj] = "place" if success else "table"
        super().finish(success, reason)


def world_team(task, potentials, **params) -> tuple[Team, FakeWorld]:
    world = FakeWorld(parse_task(task).objects)
    team = Team(task, potentials, executor=lambda team, name: WorldExecutor(world, name), world=world, **params)
    return team, world


def test_a_step_whose_done_died_with_its_robot_is_not_redone_after_the_lease():
    team, world = world_team(TWO, {"pr2": {"Cup": 2.0, "Tea": 0.1}, "baxter": {"Cup": 1.0, "Tea": 0.0}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    team.net.lose = lambda sender, to, msg: sender == "pr2"  # pr2 dies the moment its step ends...
    team.executors["pr2"].finish()
    team.robots["pr2"].step()  # ...its DONE is on record, its 'done' never arrives
    team.net.up["pr2"] = False
    run_until(team, lambda: team.of("baxter", K.WORLD_DONE), only=["baxter"])
    assert team.executors["baxter"].started == []  # the lease ran out, and the world said the Cup is placed
    assert "Cup is place" in team.of("baxter", K.WORLD_DONE)[0].reason
    assert "0.0" in team.robots["baxter"].claims.done


def test_a_partition_longer_than_the_lease_does_not_pick_an_object_up_twice():
    team, world = world_team(TWO, {"pr2": {"Cup": 2.0, "Tea": 0.0}, "baxter": {"Cup": 1.0, "Tea": 0.0}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    team.net.lose = lambda sender, to, msg: True  # the link is cut both ways; both robots go on
    run_until(team, lambda: team.of("baxter", K.PEER_GONE))
    team.cycle(40)
    assert team.executors["baxter"].started == []  # the Cup is in pr2's gripper: not to be picked again
    assert team.robots["baxter"].stats["world_blocked"] >= 1
    team.executors["pr2"].finish()  # pr2, cut off, finishes it
    run_until(team, lambda: team.of("baxter", K.WORLD_DONE))
    assert team.executors["baxter"].started == [] and team.executors["pr2"].started == ["PickAndPlace(Cup)"]


def test_a_done_the_world_contradicts_is_refused_and_the_step_stays_open():
    team, world = world_team(ONE_CUP, {"pr2": {"Cup": 1.0}, "baxter": {"Cup": 0.0}}, done_grace_s=0.5)
    team.start()
    pr2 = team.robots["pr2"]
    team.net.carry("baxter", "pr2", {"type": "done", "node": "0.0", "claim": 5})  # a forged or stale 'done'
    pr2.handle(pr2.link.poll())
    assert "0.0" not in pr2.claims.done and team.of("pr2", K.PEER_DONE) == []
    run_until(team, lambda: team.executors["pr2"].running)  # the step is open: pr2 does it
    run_until(team, lambda: team.of("pr2", K.PEER_DONE_REFUSED))  # and, past the grace, refuses the 'done'
    refused = team.of("pr2", K.PEER_DONE_REFUSED)
    assert len(refused) == 1 and refused[0].peer == "baxter" and "Cup is" in refused[0].reason
    assert pr2.stats["done_refused"] == 1


def test_a_done_the_world_shows_a_moment_later_is_believed_without_a_refusal():
    team, world = world_team(TWO, {"pr2": {"Cup": 2.0, "Tea": 0.0}, "baxter": {"Cup": 1.0, "Tea": 0.0}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    world.where["Cup"] = "held by pr2"  # baxter's view of the world lags: the 'done' comes first
    pr2 = team.robots["pr2"]
    pr2.executor.result = BehaviourResult(True)  # pr2 finishes without moving the fake world yet
    team.cycle()
    baxter = team.robots["baxter"]
    assert "0.0" not in baxter.claims.done and "0.0" in baxter.done_news.unconfirmed
    world.where["Cup"] = "place"
    team.cycle(2)
    assert "0.0" in baxter.claims.done and team.of("baxter", K.PEER_DONE_REFUSED) == []
    assert [e.peer for e in team.of("baxter", K.PEER_DONE)] == ["pr2"]


def test_a_step_whose_object_is_held_is_not_claimed_and_is_tried_again_later():
    team, world = world_team(ONE_CUP, {"pr2": {"Cup": 1.0}}, world_retry_s=0.5)
    world.where["Cup"] = "held by someone"
    team.start()
    team.cycle(5)
    pr2 = team.robots["pr2"]
    assert team.of("pr2", K.CLAIM) == [] and pr2.stats["world_blocked"] == 1
    world.where["Cup"] = "table"
    run_until(team, lambda: team.executors["pr2"].running)
    assert pr2.stats["world_blocked"] == 1  # blocked once, tried again after world_retry_s, started


def test_a_behaviour_stopped_from_outside_is_not_counted_against_the_attempts():
    team = Team(ONE_CUP, {"pr2": {"Cup": 1.0}}, max_attempts=1)
    team.start()
    for _ in range(3):  # three stray cancels: none counts, so the one attempt allowed is still there
        run_until(team, lambda: team.executors["pr2"].running)
        team.executors["pr2"].result = BehaviourResult(False, "goal preempted (cancelled by another client)",
                                                       counts_as_attempt=False)
        team.cycle()
    assert team.robots["pr2"].failures == {}
    run_until(team, lambda: team.executors["pr2"].running)
    team.executors["pr2"].finish()
    run_until(team, lambda: team.robots["pr2"].complete)
    assert len(team.of("pr2", K.FAILED)) == 3 and len(team.of("pr2", K.DONE)) == 1


def test_a_start_the_world_refuses_on_the_spot_is_no_attempt_on_record_and_is_tried_again():
    """Two robots on one object at one instant (a partition longer than the lease): the world lets one
    begin and refuses the other; the refused one never moved, so no START, and it looks again later."""
    team = Team(ONE_CUP, {"pr2": {"Cup": 1.0}}, world_retry_s=0.5)
    team.executors["pr2"].refuse = ["Cup is being picked by baxter"]
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    (lost,) = team.of("pr2", K.LOST)
    assert lost.reason == "the world refused the start: Cup is being picked by baxter"
    assert len(team.of("pr2", K.START)) == 1 and team.of("pr2", K.CLAIM)[0].claim == lost.claim
    assert team.robots["pr2"].stats["world_blocked"] == 1 and team.robots["pr2"].failures == {"0.0": 1}


def test_across_a_long_partition_the_world_keeps_an_or_to_one_branch():
    """Cut off for longer than the lease, each robot presumes the other gone; without the world each
    would take its own branch of the OR. The world shows pr2 at work on the Cup (one branch), so baxter
    leaves the Tea (the other) alone, and once the Cup is placed baxter learns the OR is decided."""
    team, world = world_team(EITHER, {"pr2": {"Cup": 2.0, "Tea": 0.0}, "baxter": {"Cup": 0.0, "Tea": 1.0}})
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    team.net.lose = lambda sender, to, msg: True
    run_until(team, lambda: team.of("baxter", K.PEER_GONE))
    team.cycle(40)
    assert team.executors["baxter"].started == []  # the Tea is free in the world, but its OR is taken
    assert team.robots["baxter"].stats["world_blocked"] >= 1
    team.executors["pr2"].finish()
    run_until(team, lambda: team.robots["baxter"].complete)
    (found,) = team.of("baxter", K.WORLD_DONE)
    assert found.label == "PickAndPlace(Cup)" and team.executors["baxter"].started == []


# --- reservations: the next step claimed while the last one ends ----------------------------------------
class EndingExecutor(TimedExecutor):
    """A timed behaviour that also says where the gripper will be when it ends: what a reservation needs."""

    def position_at_end(self):
        return (0.0, 0.0, 0.8)


def timed_team(task: dict, potentials: dict[str, dict[str, float]], length_s: float = 1.0, **params) -> Team:
    return Team(task, potentials, executor=lambda team, name: EndingExecutor(team.sim, length_s), **params)


def test_a_robot_about_to_finish_reserves_its_next_step_and_starts_it_as_the_first_ends():
    team = timed_team(CHAIN, {"pr2": {"Cup": 2.0, "Tea": 2.0}, "baxter": {"Cup": 1.0, "Tea": 1.0}},
                      reserve_lead_s=0.15)
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    cup, tea = (pr2.tree.by_label[f"PickAndPlace({o})"].id for o in ("Cup", "Tea"))
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    ends = team.executors["pr2"].end
    dones_sent_at_start: list[int] = []
    record = pr2.on_event

    def watching(event: Event) -> None:
        if event.kind is K.START:
            dones_sent_at_start.append(len(team.sent("done", "pr2")))
        record(event)

    pr2.on_event = watching
    run_until(team, lambda: pr2.claims.own is not None and pr2.claims.own.won)
    assert team.executors["pr2"].running and team.sim.now() >= ends - 0.15 - 1e-9  # won within the lead
    assert [(m["after"], m["at"]) for m in team.sent("reserve", "pr2")] == [([cup], ends)]  # chosen for then
    assert baxter.claims.holder_of(tea) == "pr2"  # granted: baxter denies anyone else the Tea now
    answer, _ = baxter.claims.on_claim("intruder", tea, 9, 100.0)
    assert answer.kind == "grant"  # (baxter's book is no robot's: only pr2's own book refuses)
    answer, _ = pr2.claims.on_claim("baxter", tea, 9, 100.0)
    assert answer.kind == "deny" and "reserved by pr2" in answer.reason
    run_until(team, lambda: team.executors["pr2"].started == ["PickAndPlace(Cup)", "PickAndPlace(Tea)"])
    done_cup = team.of("pr2", K.DONE)[0]
    start_tea = team.of("pr2", K.START)[1]
    assert start_tea.time == done_cup.time  # no round trip after the Cup: the Tea starts as it ends
    assert dones_sent_at_start[-1] == 0  # and before the team heard of the Cup's 'done'
    assert pr2.stats["reservations"] == 1 and team.executors["baxter"].started == []
    run_until(team, lambda: all(r.finished for r in team.robots.values()))


def test_a_free_teammate_closer_to_the_reserved_step_takes_it_but_starts_only_after_the_done():
    """The reservation is judged as its claimant chose it (with the running step counted as done); a
    free robot that outranks it denies it and reserves the step itself, and starts only on the 'done'."""
    team = timed_team(CHAIN, {"pr2": {"Cup": 2.0, "Tea": 1.0}, "baxter": {"Cup": 1.0, "Tea": 5.0}},
                      reserve_lead_s=0.15)
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    cup, tea = (pr2.tree.by_label[f"PickAndPlace({o})"].id for o in ("Cup", "Tea"))
    team.start()
    run_until(team, lambda: team.executors["pr2"].running)
    run_until(team, lambda: baxter.claims.own is not None and baxter.claims.own.won)
    assert "free and closer" in team.of("baxter", K.DENY)[0].reason
    # Judged, and taken, for the time pr2 chose it for (when the Cup ends), not for now.
    assert [(m["after"], m["at"]) for m in team.sent("reserve", "baxter")] == [
        (m["after"], m["at"]) for m in team.sent("reserve", "pr2")] == [([cup], team.executors["pr2"].end)]
    assert team.executors["pr2"].running and not team.executors["baxter"].running
    while team.executors["pr2"].running:  # the THEN holds: no Tea while the Cup is under way
        team.cycle()
        assert not team.executors["baxter"].started or cup in baxter.claims.done
    run_until(team, lambda: team.executors["baxter"].started == ["PickAndPlace(Tea)"])
    assert team.of("baxter", K.START)[0].time >= team.of("pr2", K.DONE)[0].time
    assert team.executors["pr2"].started == ["PickAndPlace(Cup)"]


@pytest.mark.parametrize("at", [-1e308, 1e308, 0.0])
def test_a_reservation_for_a_far_off_or_past_time_is_judged_as_of_now(at):
    """A teammate's time decides nothing beyond a reservation's reach: a garbled one is answered as a
    claim made now, and never spreads activation for 1e308 seconds."""
    team = timed_team(CHAIN, {"pr2": {"Cup": 2.0, "Tea": 1.0}, "baxter": {"Cup": 1.0, "Tea": 5.0}},
                      reserve_lead_s=0.15)
    baxter = team.robots["baxter"]
    cup, tea = (baxter.tree.by_label[f"PickAndPlace({o})"].id for o in ("Cup", "Tea"))
    team.start()
    baxter.handle([{"type": "reserve", "robot": "pr2", "node": tea, "claim": 1001, "potential": 0.5,
                    "after": [cup], "at": at}])
    (answer,) = [m for m in team.net.queues["pr2"] if m["type"] in ("grant", "deny")]
    assert answer["type"] == "deny" and "free and closer" in answer["reason"]
    assert [m["at"] for m in team.sent("reserve", "baxter")] == [pytest.approx(team.sim.now())]


def test_a_reservation_whose_step_before_it_fails_is_given_up():
    team = timed_team(CHAIN, {"pr2": {"Cup": 2.0, "Tea": 2.0}, "baxter": {"Cup": 1.0, "Tea": 1.0}},
                      reserve_lead_s=0.15, max_attempts=1)
    pr2, baxter = team.robots["pr2"], team.robots["baxter"]
    tea = pr2.tree.by_label["PickAndPlace(Tea)"].id
    team.start()
    run_until(team, lambda: pr2.claims.own is not None and pr2.claims.own.won)
    executor = team.executors["pr2"]
    executor.end = float("inf")  # the Cup will not end on its own: it fails
    executor.finish(success=False, reason="dropped it")
    team.cycle()
    lost = team.of("pr2", K.LOST)
    assert lost and "reservation given up" in lost[-1].reason and "did not finish" in lost[-1].reason
    assert pr2.claims.own is None and baxter.claims.holder_of(tea) is None  # released
    assert executor.started == ["PickAndPlace(Cup)"]  # never the Tea before its Cup
    run_until(team, lambda: team.executors["baxter"].started == ["PickAndPlace(Cup)"])


def test_with_no_lead_a_robot_claims_only_when_free():
    team = timed_team(CHAIN, {"pr2": {"Cup": 2.0, "Tea": 2.0}}, reserve_lead_s=0.0)
    team.start()
    run_until(team, lambda: len(team.executors["pr2"].started) == 2)
    assert team.sent("reserve") == [] and team.robots["pr2"].stats["reservations"] == 0
