"""PeerTransport over real ZeroMQ sockets on 127.0.0.1 (free ports): delivery, late peers, bad senders."""

from __future__ import annotations

import json
import logging
import os
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zmq
from test_peers_wire import EXAMPLES

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.peers import wire
from multi_robot_task_tree.peers.faults import FaultConfig
from multi_robot_task_tree.peers.team import curve_for, load_key_pair, load_team, write_team
from multi_robot_task_tree.peers.transport import Endpoint, PeerTransport, TransportError, free_ports
from multi_robot_task_tree.peers.wire import WIRE_VERSION, WireError, encode
from multi_robot_task_tree.tree.nodes import NodeState

pytestmark = pytest.mark.slow  # real ZeroMQ sockets and timeouts

LINK_UP_S = 3.0


def endpoints(*names: str) -> list[Endpoint]:
    return [Endpoint(name, "127.0.0.1", port) for name, port in zip(names, free_ports(len(names)), strict=True)]


def start(me: Endpoint, team: list[Endpoint], **kwargs) -> PeerTransport:
    return PeerTransport(me, [peer for peer in team if peer != me], **kwargs)


@pytest.fixture
def team_of():
    """Start n robots all-to-all and wait for every link; close them all after the test."""
    started: list[PeerTransport] = []

    def make(*names: str, **kwargs) -> list[PeerTransport]:
        team = endpoints(*names)
        transports = [start(me, team, **kwargs) for me in team]
        started.extend(transports)
        for transport in transports:
            assert transport.wait_connected(LINK_UP_S), f"{transport.me.robot}: links not up"
        return transports

    yield make
    for transport in started:
        transport.close()


def poll_until(transport: PeerTransport, count: int, timeout_s: float = 3.0) -> list[dict]:
    received: list[dict] = []
    deadline = time.monotonic() + timeout_s
    while len(received) < count and time.monotonic() < deadline:
        received += transport.poll(0.05)
    return received


def settle(transport: PeerTransport, wait_s: float = 0.3) -> list[dict]:
    """Whatever arrives within ``wait_s`` (for checking that something does NOT arrive)."""
    received: list[dict] = []
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        received += transport.poll(0.02)
    return received


# -- endpoints ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("pr2@127.0.0.1:5601", Endpoint("pr2", "127.0.0.1", 5601)),
        ("baxter@baxter-pc.lab:5602", Endpoint("baxter", "baxter-pc.lab", 5602)),
        ("r_1@[::1]:7000", Endpoint("r_1", "::1", 7000)),
    ],
)
def test_endpoint_parse(text, expected):
    assert Endpoint.parse(text) == expected
    assert Endpoint.parse(str(expected)) == expected


def test_endpoint_url():
    assert Endpoint("pr2", "10.0.0.5", 5601).url == "tcp://10.0.0.5:5601"
    assert Endpoint("pr2", "::1", 5601).url == "tcp://[::1]:5601"


@pytest.mark.parametrize(
    "text, reason",
    [
        ("127.0.0.1:5601", "not robot@host:port"),
        ("pr2@127.0.0.1", "not robot@host:port"),
        ("pr2@127.0.0.1:http", "port 'http' is not a number"),
        ("pr2@127.0.0.1:70000", "not in 1..65535"),
        ("pr 2@127.0.0.1:5601", "robot name"),
        ("pr2@bad host:5601", "host"),
    ],
)
def test_endpoint_parse_errors(text, reason):
    with pytest.raises(InputError) as err:
        Endpoint.parse(text, file="team.yaml", path="robots.pr2.endpoint")
    assert str(err.value).startswith("team.yaml: robots.pr2.endpoint: ")
    assert reason in str(err.value)


def test_free_ports_are_distinct_and_bindable():
    ports = free_ports(5)
    assert len(set(ports)) == 5
    with zmq.Context() as context, context.socket(zmq.ROUTER) as sock:
        for port in ports:
            sock.bind(f"tcp://127.0.0.1:{port}")


def test_bad_team_lists():
    me, other = endpoints("pr2", "baxter")
    with pytest.raises(InputError, match="own peer"):
        PeerTransport(me, [me, other])
    with pytest.raises(InputError, match="baxter listed more than once"):
        PeerTransport(me, [other, other])


def test_port_in_use_is_a_clear_error(team_of):
    (pr2, baxter) = team_of("pr2", "baxter")
    with pytest.raises(TransportError, match=f"robot pr3 cannot listen on {pr2.me.url}"):
        PeerTransport(Endpoint("pr3", "127.0.0.1", pr2.me.port), [])


def test_host_may_be_a_name():
    port_a, port_b = free_ports(2)
    a = PeerTransport(Endpoint("a", "localhost", port_a), [Endpoint("b", "localhost", port_b)])
    b = PeerTransport(Endpoint("b", "localhost", port_b), [Endpoint("a", "localhost", port_a)])
    try:
        assert a.wait_connected(LINK_UP_S)
        a.send({"type": "release", "node": "0", "claim": 1})
        assert [m["type"] for m in poll_until(b, 1)] == ["release"]
    finally:
        a.close()
        b.close()


# -- delivery ----------------------------------------------------------------------------------------


def test_every_type_round_trips_over_sockets(team_of):
    pr2, baxter = team_of("pr2", "baxter")
    for kind, body in EXAMPLES.items():
        pr2.send({"type": kind, **body})
    received = poll_until(baxter, len(EXAMPLES))
    assert [m["type"] for m in received] == list(EXAMPLES)
    for msg in received:
        assert {k: msg[k] for k in EXAMPLES[msg["type"]]} == EXAMPLES[msg["type"]]
        assert msg["robot"] == "pr2" and msg["v"] == WIRE_VERSION
    assert [m["seq"] for m in received] == list(range(len(EXAMPLES)))
    assert baxter.stats.messages_received == len(EXAMPLES)
    assert baxter.stats.received_by_type == {kind: 1 for kind in EXAMPLES}
    assert pr2.stats.sent_by_type == {kind: 1 for kind in EXAMPLES}
    assert pr2.stats.bytes_sent == baxter.stats.bytes_received > 0
    assert baxter.stats.rejected == 0


def test_send_fills_common_fields_and_leaves_the_callers_dict_alone(team_of):
    pr2, baxter = team_of("pr2", "baxter")
    msg = {"type": "claim", "node": "0.1", "claim": 4, "potential": 2.5}
    before = time.time()
    pr2.send(msg)
    pr2.send(msg)
    pr2.send({**msg, "time": 12.0, "seq": 40})
    pr2.send(msg)
    assert msg == {"type": "claim", "node": "0.1", "claim": 4, "potential": 2.5}
    received = poll_until(baxter, 4)
    assert [m["seq"] for m in received] == [0, 1, 40, 41]  # a caller's seq is kept and never gone back on
    assert before <= received[0]["time"] <= time.time()
    assert received[2]["time"] == 12.0


def test_clock_is_configurable(team_of):
    pr2, baxter = team_of("pr2", "baxter", clock=lambda: 99.5)
    pr2.send({"type": "release", "node": "0", "claim": 1})
    assert poll_until(baxter, 1)[0]["time"] == 99.5


def test_send_refuses_bad_messages_and_unknown_peers(team_of):
    pr2, baxter = team_of("pr2", "baxter")
    with pytest.raises(WireError, match="cannot send as 'baxter'"):
        pr2.send({"type": "release", "node": "0", "claim": 1, "robot": "baxter"})
    with pytest.raises(WireError, match="release.claim"):
        pr2.send({"type": "release", "node": "0", "claim": -1})
    with pytest.raises(ValueError, match="'nobody' is not a peer of pr2"):
        pr2.send({"type": "release", "node": "0", "claim": 1}, to="nobody")
    assert settle(baxter, 0.1) == []


def test_three_robots_all_to_all_in_order(team_of):
    robots = team_of("pr2", "baxter", "youbot")
    per_robot = 200
    for i in range(per_robot):
        for robot in robots:
            robot.send({"type": "claim", "node": f"0.{i % 7}", "claim": i, "potential": i / 10})
    for robot in robots:
        received = poll_until(robot, 2 * per_robot)
        assert len(received) == 2 * per_robot
        senders = {m["robot"] for m in received}
        assert senders == {r.me.robot for r in robots} - {robot.me.robot}
        for sender in senders:  # per sender, in the order sent
            assert [m["seq"] for m in received if m["robot"] == sender] == list(range(per_robot))
        assert robot.stats.messages_sent == 2 * per_robot
        assert robot.stats.send_dropped == 0


def test_send_to_one_peer(team_of):
    pr2, baxter, youbot = team_of("pr2", "baxter", "youbot")
    pr2.send({"type": "grant", "node": "0.2", "claim": 9, "to": "youbot"}, to="youbot")
    assert [m["type"] for m in poll_until(youbot, 1)] == ["grant"]
    assert settle(baxter, 0.2) == []


def test_poll_waits_its_timeout_and_no_longer_than_a_message_takes(team_of):
    """poll() waits out its timeout when nothing comes, returns on arrival, and never blocks without one.

    The bounds are the timeouts themselves, not guesses at how fast this machine is: a poll that returned
    a message before its 30 s timeout woke on the message; a poll without a timeout that took a tenth of
    the 30 s did block.
    """
    pr2, baxter = team_of("pr2", "baxter")
    started = time.monotonic()
    assert baxter.poll(0.2) == []
    assert time.monotonic() - started >= 0.19
    pr2.send({"type": "release", "node": "0", "claim": 1})
    started = time.monotonic()
    assert len(baxter.poll(30.0)) == 1
    assert time.monotonic() - started < 30.0
    started = time.monotonic()
    assert baxter.poll() == []
    assert time.monotonic() - started < 3.0


# -- peers that are late, gone, or slow ------------------------------------------------------------------


def test_late_peer_gets_what_is_sent_after_its_link_is_up():
    """Messages sent before the peer's link is up are dropped and counted, never queued and replayed."""
    me, late = endpoints("pr2", "baxter")
    pr2 = PeerTransport(me, [late])
    baxter = None
    try:
        for i in range(5):
            pr2.send({"type": "release", "node": "0", "claim": i})
        assert pr2.stats.send_dropped == 5 and pr2.stats.send_dropped_by_peer == {"baxter": 5}
        assert pr2.connected_peers() == set()
        time.sleep(0.3)  # the peer is really late: several reconnect attempts fail first
        baxter = PeerTransport(late, [me])
        assert pr2.wait_connected(LINK_UP_S)
        for i in range(5, 8):
            pr2.send({"type": "release", "node": "0", "claim": i})
        received = poll_until(baxter, 3)
        assert [m["claim"] for m in received] == [5, 6, 7]
        assert settle(baxter, 0.2) == []
    finally:
        pr2.close()
        if baxter:
            baxter.close()


def test_a_robot_that_only_polls_notices_its_links_go_up_and_down(caplog):
    """poll reads the links' socket events it woke for (and all of them now and then), not on every wake."""
    caplog.set_level(logging.INFO, logger="multi_robot_task_tree.peers")
    me, other = endpoints("pr2", "baxter")
    pr2 = PeerTransport(me, [other])
    baxter = PeerTransport(other, [me])

    def polled_until(text: str) -> bool:
        deadline = time.monotonic() + LINK_UP_S
        while time.monotonic() < deadline:
            pr2.poll(0.05)
            if any(text in r.getMessage() for r in caplog.records):
                return True
        return False

    try:
        assert polled_until("robot pr2: link to baxter at")
        baxter.close()
        assert polled_until("robot pr2: link to baxter is down")
    finally:
        pr2.close()
        baxter.close()


def test_restarted_peer_is_redialled_on_the_same_endpoint():
    me, other = endpoints("pr2", "baxter")
    pr2 = PeerTransport(me, [other])
    baxter = PeerTransport(other, [me])
    try:
        assert pr2.wait_connected(LINK_UP_S)
        pr2.send({"type": "release", "node": "0", "claim": 1})
        assert len(poll_until(baxter, 1)) == 1
        baxter.close()
        deadline = time.monotonic() + LINK_UP_S
        while pr2.connected_peers() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert pr2.connected_peers() == set()
        baxter = PeerTransport(other, [me])
        assert pr2.wait_connected(LINK_UP_S)
        pr2.send({"type": "release", "node": "0", "claim": 2})
        assert [m["claim"] for m in poll_until(baxter, 1)] == [2]
    finally:
        pr2.close()
        baxter.close()


@pytest.mark.timeout(300)  # a blocking send never returns: this catches a hang, it is not a speed bound
def test_send_never_blocks_on_a_peer_that_does_not_read():
    """A peer that stops reading fills its queues; from then on sends are dropped and counted, never waited on.

    Nothing here is timed: a send that blocked would never return (the reader never reads), so the
    test would hang, which the timeout above reports. What is asserted is that every one of the sends
    came back and that the ones past the queues' capacity were dropped, not queued.
    """
    me, stuck = endpoints("pr2", "baxter")
    with zmq.Context() as context, context.socket(zmq.ROUTER) as reader:  # a peer that never reads
        reader.setsockopt(zmq.RCVHWM, 1)
        reader.bind(stuck.url)
        pr2 = PeerTransport(me, [stuck], send_hwm=10)
        try:
            assert pr2.wait_connected(LINK_UP_S)
            big = wire.states([wire.node_status(f"0.{i}", NodeState(0.1, 0.2)) for i in range(400)])
            assert 30_000 < len(encode({"v": WIRE_VERSION, "robot": "pr2", "seq": 0, "time": 0.0, **big})) < 65536
            for _ in range(1000):  # ~40 MB: far more than the queues and socket buffers hold
                pr2.send(big)
            assert pr2.stats.send_dropped > 0
            assert pr2.stats.messages_sent + pr2.stats.send_dropped == 1000
        finally:
            pr2.close()
            reader.close(linger=0)


# -- senders that misbehave ------------------------------------------------------------------------------


@pytest.fixture
def target(team_of):
    """pr2, whose team is baxter and youbot; ``raw(routing_id)`` makes a bare DEALER connected to it."""
    team = endpoints("pr2", "baxter", "youbot")
    pr2 = start(team[0], team)
    context = zmq.Context()
    sockets = []

    def raw(routing_id: bytes | None) -> zmq.Socket:
        sock = context.socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 0)
        if routing_id is not None:
            sock.setsockopt(zmq.ROUTING_ID, routing_id)
        sock.connect(pr2.me.url)
        sockets.append(sock)
        return sock

    yield pr2, raw
    for sock in sockets:
        sock.close(linger=0)
    context.term()
    pr2.close()


def valid(robot: str, seq: int = 0) -> bytes:
    return encode({"v": WIRE_VERSION, "type": "release", "robot": robot, "seq": seq, "time": 1.0, "node": "0.1", "claim": 3})


def wait_for(transport: PeerTransport, condition, timeout_s: float = 3.0) -> list[dict]:
    received: list[dict] = []
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        received += transport.poll(0.02)
    assert condition(), transport.stats
    return received


def test_garbage_is_dropped_and_counted_and_the_receiver_keeps_working(target):
    pr2, raw = target
    garbage = [
        os.urandom(200),
        b"\xff\xfe\x00",
        json.dumps({"v": WIRE_VERSION, "type": "claim", "robot": "baxter"}).encode(),  # valid JSON, wrong schema
        json.dumps([1, 2, 3]).encode(),
        json.dumps({"v": 9, "type": "hello"}).encode(),
        b"[" * 60_000,  # under the wire limit, far too deep
        valid("baxter").replace(b'"claim":3', b'"claim":NaN'),
    ]
    for data in garbage:
        raw(None).send(data)
    raw(None).send_multipart([valid("baxter"), b"trailing frame"])
    raw(None).send(valid("baxter", seq=1))
    received = wait_for(pr2, lambda: pr2.stats.messages_received >= 1 and pr2.stats.malformed >= len(garbage) + 1)
    assert [(m["robot"], m["seq"]) for m in received] == [("baxter", 1)]
    assert pr2.stats.malformed == len(garbage) + 1
    assert pr2.stats.bytes_received >= 60_000


def test_a_connection_that_sent_one_invalid_message_is_ignored_from_then_on(target):
    """Our robots encode with decode's checks: a connection that sends garbage is not one of ours."""
    pr2, raw = target
    sock = raw(None)
    sock.send(b"not json")
    for seq in range(5):
        sock.send(valid("baxter", seq))
    wait_for(pr2, lambda: pr2.stats.bad_connection == 5)
    assert pr2.stats.malformed == 1 and pr2.stats.messages_received == 0
    raw(None).send(valid("baxter", 9))  # a new connection starts with a clean slate
    assert [m["seq"] for m in wait_for(pr2, lambda: pr2.stats.messages_received == 1)] == [9]


def test_a_frame_over_zeromqs_limit_disconnects_the_sender_only(target):
    pr2, raw = target
    flooder = raw(b"baxter")
    flooder.send(b"x" * (2 * 1024 * 1024))
    youbot = raw(b"youbot")
    youbot.send(valid("youbot"))
    received = wait_for(pr2, lambda: pr2.stats.messages_received >= 1)
    assert received[0]["robot"] == "youbot"
    assert pr2.stats.bytes_received < 1024 * 1024  # the big frame was never buffered


def test_plain_links_know_no_identity_only_team_names(target):
    """Without CURVE nothing ties a connection to a robot: routing ids and names are the sender's word.

    docs/wire.md says so; this pins it down, so that nobody mistakes plain mode for an authenticated one.
    """
    pr2, raw = target
    raw(b"baxter").send(valid("youbot"))  # a routing id proves nothing
    raw(None).send(valid("baxter"))
    raw(b"mallory").send(valid("mallory"))  # not on the team: dropped
    received = wait_for(pr2, lambda: pr2.stats.messages_received >= 2 and pr2.stats.rejected >= 1)
    assert sorted(m["robot"] for m in received) == ["baxter", "youbot"]
    assert pr2.stats.unknown_sender == 1 and pr2.stats.spoofed == 0
    assert settle(pr2, 0.2) == []


def test_a_burst_of_garbage_logs_about_one_line_per_second(target, caplog):
    pr2, raw = target
    caplog.set_level(logging.WARNING, logger="multi_robot_task_tree.peers")
    sent = 0
    started = time.monotonic()
    while time.monotonic() - started < 1.5:  # a new connection for every frame, so none is ignored yet
        raw(None).send(os.urandom(30))
        sent += 1
        pr2.poll(0.005)
    wait_for(pr2, lambda: pr2.stats.malformed == sent, timeout_s=10)
    lines = [r.getMessage() for r in caplog.records if r.name == "multi_robot_task_tree.peers"]
    # Plain connections share one log key: at most one line per second for all of them together.
    assert sent > 50
    assert 1 <= len(lines) <= 3, lines
    assert all("plain connection" in line for line in lines)
    assert len(lines) == 1 or any("more like it" in line for line in lines)


# -- fault injection -------------------------------------------------------------------------------------


def release(i: int) -> dict:
    return {"type": "release", "node": "0", "claim": i}


def test_fault_config_from_dict():
    config = FaultConfig.from_dict({"drop": 0.2, "delay_s": 0.01, "jitter_s": 0.1, "duplicate": 0.1,
                                    "partitions": [[["pr2"], ["baxter", "youbot"]]], "partition_end_s": 3,
                                    "seed": 7})
    assert config.partitions == [({"pr2"}, {"baxter", "youbot"})]
    assert config.enabled and config.partition_end_s == 3 and config.seed == 7
    assert not FaultConfig.from_dict(None).enabled
    assert not FaultConfig().enabled


@pytest.mark.parametrize(
    "data, where, reason",
    [
        ({"drop": 1.5}, "robots.pr2.fault.drop", "probability in 0..1"),
        ({"drop": "lots"}, "robots.pr2.fault.drop", "probability"),
        ({"delay_s": -1}, "robots.pr2.fault.delay_s", "time >= 0"),
        ({"jitter_s": float("nan")}, "robots.pr2.fault.jitter_s", "time >= 0"),
        ({"dorp": 0.1}, "robots.pr2.fault.dorp", "did you mean 'drop'?"),
        ({"partitions": [["pr2", "baxter"]]}, "robots.pr2.fault.partitions[0]", "pair of robot lists"),
        ({"partitions": [[["pr2"], ["pr2"]]]}, "robots.pr2.fault.partitions[0]", "pr2 is on both sides"),
        ({"partitions": [[["pr 2"], ["x"]]]}, "robots.pr2.fault.partitions[0]", "robot names"),
        ({"partition_start_s": 5, "partition_end_s": 1}, "robots.pr2.fault.partition_end_s", ">= partition_start_s"),
        ({"seed": 1.5}, "robots.pr2.fault.seed", "integer"),
        ([0.1], "robots.pr2.fault", "mapping"),
    ],
)
def test_fault_config_errors_name_file_field_and_reason(data, where, reason):
    with pytest.raises(InputError) as err:
        FaultConfig.from_dict(data, file="scenario.yaml", path="robots.pr2.fault")
    assert err.value.file == "scenario.yaml" and err.value.path == where
    assert reason in err.value.reason


def test_drop_loses_about_that_fraction_and_is_seeded(team_of):
    pr2, baxter = team_of("pr2", "baxter", fault=FaultConfig(drop=0.2, seed=11))
    for i in range(1000):
        pr2.send(release(i))
    first = [m["claim"] for m in poll_until(baxter, 1000, timeout_s=1.0)]
    assert 150 <= 1000 - len(first) <= 250
    assert pr2.stats.fault_dropped == 1000 - len(first) and pr2.stats.messages_sent == len(first)
    # The same seed loses the same messages again (a failing campaign run can be replayed).
    again, baxter_again = team_of("pr2", "baxter", fault=FaultConfig(drop=0.2, seed=11))
    for i in range(1000):
        again.send(release(i))
    assert [m["claim"] for m in poll_until(baxter_again, len(first), timeout_s=1.0)] == first


def test_delay_holds_messages_back(team_of):
    pr2, baxter = team_of("pr2", "baxter", fault=FaultConfig(delay_s=0.15))
    sent_at = time.monotonic()
    pr2.send(release(1))
    assert baxter.poll(0.05) == []
    # The sender flushes due copies on its own send/poll; the controller polls every cycle.
    received = []
    while not received and time.monotonic() - sent_at < 30:
        pr2.poll(0.01)
        received = baxter.poll(0.0)
    assert received, "the delayed copy never arrived"
    assert time.monotonic() - sent_at >= 0.15
    assert pr2.stats.fault_delayed == 1


def test_sender_poll_wakes_up_for_a_due_copy(team_of):
    """A sender blocked in poll() sends a delayed copy when it is due, not when its own poll ends.

    Checked by order, not by a time bound: the copy must reach the receiver before the sender's 2 s
    poll returns (nothing arrives for the sender, so that poll waits all of it).
    """
    pr2, baxter = team_of("pr2", "baxter", fault=FaultConfig(delay_s=0.1))
    arrived: list[float] = []
    receiver = threading.Thread(target=lambda: baxter.poll(20.0) and arrived.append(time.monotonic()))
    receiver.start()
    started = time.monotonic()
    pr2.send(release(1))
    assert pr2.poll(2.0) == []
    sender_poll_ended = time.monotonic()
    receiver.join()
    assert arrived, "the delayed copy never arrived"
    assert 0.1 <= arrived[0] - started
    assert arrived[0] < sender_poll_ended


def test_jitter_reorders_and_duplicate_copies_but_nothing_is_lost(team_of):
    pr2, baxter = team_of("pr2", "baxter", fault=FaultConfig(jitter_s=0.05, duplicate=0.3, seed=3))
    for i in range(300):
        pr2.send(release(i))
    received: list[int] = []
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline and len(received) < 300 + pr2.stats.fault_duplicated:
        pr2.poll(0.005)
        received += [m["claim"] for m in baxter.poll(0.0)]
    assert sorted(set(received)) == list(range(300))
    assert len(received) - 300 == pr2.stats.fault_duplicated
    assert 50 <= pr2.stats.fault_duplicated <= 130
    assert received != sorted(received)  # reordered


def test_partition_that_heals(team_of):
    heal_s = 6.0  # after the transports started (each starts its receive process first)
    cut = FaultConfig(partitions=[({"pr2"}, {"baxter", "youbot"})], partition_end_s=heal_s)
    started = time.monotonic()
    pr2, baxter, youbot = team_of("pr2", "baxter", "youbot", fault=cut)
    ready = time.monotonic()  # every partition started before this (each at its transport's start)
    assert ready - started < heal_s - 0.5, "the team took too long to start for this test"
    for robot in (pr2, baxter, youbot):
        robot.send(release(1))
    assert sorted(m["robot"] for m in settle(youbot, 0.1)) == ["baxter"]  # baxter <-> youbot still talk
    assert sorted(m["robot"] for m in settle(baxter, 0.1)) == ["youbot"]
    assert settle(pr2, 0.1) == []
    assert pr2.stats.fault_dropped == 2 and baxter.stats.fault_dropped == 1
    time.sleep(max(0.0, heal_s + 0.05 - (time.monotonic() - ready)))
    for robot in (pr2, baxter, youbot):
        robot.send(release(2))
    assert sorted(m["robot"] for m in poll_until(pr2, 2)) == ["baxter", "youbot"]
    assert "pr2" in {m["robot"] for m in poll_until(baxter, 2)}


# -- CURVE: peers prove who they are ---------------------------------------------------------------------

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "make_team_keys"


@pytest.fixture
def curve_team(tmp_path, team_of):
    """A team of three with keys from write_team; returns (transports by name, team, key dir)."""
    team_endpoints = endpoints("pr2", "baxter", "youbot")
    write_team(tmp_path, team_endpoints)
    team = load_team(tmp_path / "team.yaml")
    transports = {}
    for me in team_endpoints:
        transports[me.robot] = PeerTransport(me, team.peers_of(me.robot), curve=curve_for(team, me.robot))
    yield transports, team, tmp_path
    for transport in transports.values():
        transport.close()


def test_curve_team_talks_all_to_all(curve_team, caplog):
    caplog.set_level(logging.DEBUG)
    transports, team, key_dir = curve_team
    for transport in transports.values():
        assert transport.wait_connected(LINK_UP_S)
    for transport in transports.values():
        transport.send({"type": "heartbeat", "tree": "ab", "incarnation": 1, "busy": False, "complete": False,
                        "formed": True})
    for name, transport in transports.items():
        assert sorted(m["robot"] for m in poll_until(transport, 2)) == sorted(set(transports) - {name})
        assert transport.stats.rejected == 0 and transport.stats.auth_refused == 0
    # Keys never reach the logs, not even the public ones.
    keys = [key.decode() for key in team.public_keys.values()]
    keys += [load_key_pair(key_dir / f"{name}.key_secret")[1].decode() for name in transports]
    assert not [key for key in keys if key in caplog.text]
    assert not any(key in repr(curve_for(team, "pr2")) for key in keys)


INTRUDER = r"""
import sys, time, json, zmq
url, server_key, name, version = sys.argv[1], sys.argv[2].encode(), sys.argv[3], int(sys.argv[5])
public, secret = zmq.curve_keypair()           # a key of its own: not on the team
context = zmq.Context()
sock = context.socket(zmq.DEALER)
sock.setsockopt(zmq.LINGER, 0)
sock.setsockopt(zmq.ROUTING_ID, name.encode())  # and it says it is a teammate
if server_key:
    sock.curve_serverkey, sock.curve_publickey, sock.curve_secretkey = server_key, public, secret
sock.connect(url)
deadline = time.time() + float(sys.argv[4])
seq = 0
while time.time() < deadline:
    for node in ("0", "0.0", "0.1"):
        msg = {"v": version, "type": "done", "robot": name, "seq": seq, "time": time.time(), "node": node, "claim": 1}
        try:
            sock.send(json.dumps(msg).encode(), zmq.NOBLOCK)
        except zmq.Again:
            pass
        seq += 1
    time.sleep(0.01)
print(seq)
"""


@pytest.mark.parametrize("with_curve", [True, False], ids=["unknown key", "no CURVE at all"])
def test_an_intruder_gets_nothing_through(curve_team, with_curve):
    transports, team, _ = curve_team
    pr2, baxter = transports["pr2"], transports["baxter"]
    assert baxter.wait_connected(LINK_UP_S)
    server_key = team.public_keys["pr2"].decode() if with_curve else ""
    intruder = subprocess.Popen([sys.executable, "-c", INTRUDER, pr2.me.url, server_key, "baxter", "1.0",
                                 str(WIRE_VERSION)],
                                stdout=subprocess.PIPE, text=True)
    received = []
    while intruder.poll() is None:
        received += pr2.poll(0.05)
        baxter.send({"type": "release", "node": "0.1", "claim": 2}, to="pr2")  # the real baxter, meanwhile
    assert intruder.returncode == 0 and int(intruder.stdout.read()) > 100
    received += settle(pr2, 0.2)
    assert received and {m["type"] for m in received} == {"release"}  # the real baxter only
    assert pr2.stats.received_by_type == {"release": len(received)}
    if with_curve:
        assert pr2.stats.auth_refused >= 1


def test_a_teammates_key_cannot_speak_for_another_robot(curve_team):
    transports, team, key_dir = curve_team
    pr2 = transports["pr2"]
    transports["youbot"].close()  # so its name is free on pr2's ROUTER (a live name is handed over)
    public, secret = load_key_pair(key_dir / "baxter.key_secret")
    with zmq.Context() as context, context.socket(zmq.DEALER) as sock:
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.ROUTING_ID, b"youbot")  # baxter's key, youbot's name on link and message
        sock.curve_serverkey, sock.curve_publickey, sock.curve_secretkey = team.public_keys["pr2"], public, secret
        sock.connect(pr2.me.url)
        sock.send(valid("youbot"))
        wait_for(pr2, lambda: pr2.stats.spoofed >= 1)
        sock.close(linger=0)
    assert pr2.stats.messages_received == 0


def test_plain_links_say_so_at_start(caplog):
    caplog.set_level(logging.WARNING, logger="multi_robot_task_tree.peers")
    me, other = endpoints("pr2", "baxter")
    with PeerTransport(me, [other]):
        pass
    assert "peer links are PLAIN (no CURVE)" in caplog.text


def test_curve_needs_a_key_for_every_peer(tmp_path):
    me, other, third = endpoints("pr2", "baxter", "youbot")
    write_team(tmp_path, [me, other])
    curve = curve_for(load_team(tmp_path / "team.yaml"), "pr2")
    with pytest.raises(InputError, match="no public key for robot youbot"):
        PeerTransport(me, [other, third], curve=curve)


# -- key files and the team file -------------------------------------------------------------------------


def test_make_team_keys_writes_private_keys_and_a_team_file(tmp_path):
    out = tmp_path / "team"
    result = subprocess.run([str(SCRIPT), "--out", str(out), "pr2@10.0.0.5:5601", "baxter@baxter-pc:5602"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    for name in ("pr2", "baxter"):
        for suffix in (".key_secret", ".key"):
            assert stat.S_IMODE(os.stat(out / f"{name}{suffix}").st_mode) == 0o600
    team = load_team(out / "team.yaml")
    assert team.robots == ["pr2", "baxter"]
    assert team.member("baxter").endpoint == Endpoint("baxter", "baxter-pc", 5602)
    assert team.peers_of("pr2") == [Endpoint("baxter", "baxter-pc", 5602)]
    assert curve_for(team, "pr2").public_key == team.public_keys["pr2"]
    import zmq.auth  # ZeroMQ's own reader understands our key files
    assert zmq.auth.load_certificate(out / "pr2.key_secret") == load_key_pair(out / "pr2.key_secret")
    secret = load_key_pair(out / "pr2.key_secret")[1].decode()
    assert secret not in result.stdout + result.stderr + (out / "team.yaml").read_text()

    again = subprocess.run([str(SCRIPT), "--out", str(out), "pr2@10.0.0.5:5601"], capture_output=True, text=True,
                           timeout=60)
    assert again.returncode == 2 and "exists already; pass --force" in again.stderr
    assert "Traceback" not in again.stderr
    forced = subprocess.run([str(SCRIPT), "--force", "--out", str(out), "pr2@10.0.0.5:5601"],
                            capture_output=True, text=True, timeout=60)
    assert forced.returncode == 0 and load_team(out / "team.yaml").robots == ["pr2"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["pr2@10.0.0.5"], "argument 1: 'pr2@10.0.0.5' is not robot@host:port"),
        (["pr2@a:1", "pr2@b:2"], "robot pr2 is given twice"),
        (["pr2@a:1", "baxter@a:1"], "same host:port"),
    ],
)
def test_make_team_keys_bad_input(tmp_path, args, message):
    result = subprocess.run([str(SCRIPT), "--out", str(tmp_path), *args], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "team.yaml").exists()


def test_make_team_keys_help():
    result = subprocess.run([str(SCRIPT), "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    assert "--out DIR" in result.stdout and "robot@host:port" in result.stdout and "0600" in result.stdout


def test_a_secret_key_open_to_others_is_refused(tmp_path):
    me, other = endpoints("pr2", "baxter")
    write_team(tmp_path, [me, other])
    team = load_team(tmp_path / "team.yaml")
    os.chmod(tmp_path / "pr2.key_secret", 0o644)
    with pytest.raises(InputError) as err:
        curve_for(team, "pr2")
    assert err.value.file == str(tmp_path / "pr2.key_secret")
    assert "open to group and others (mode 0644)" in err.value.reason and "chmod 600" in err.value.reason
    os.chmod(tmp_path / "pr2.key_secret", 0o640)
    with pytest.raises(InputError, match="open to group "):
        curve_for(team, "pr2")
    os.chmod(tmp_path / "pr2.key_secret", 0o600)
    assert curve_for(team, "pr2").public_key == team.public_keys["pr2"]
    with pytest.raises(InputError, match="not the one .* lists for baxter"):
        curve_for(team, "baxter", tmp_path / "pr2.key_secret")
    with pytest.raises(InputError, match="no such key file"):
        curve_for(team, "pr2", tmp_path / "missing.key_secret")
    (tmp_path / "junk.key_secret").write_text("hello")
    os.chmod(tmp_path / "junk.key_secret", 0o600)
    with pytest.raises(InputError, match="not a secret key file"):
        curve_for(team, "pr2", tmp_path / "junk.key_secret")


KEY = "E+-[K9!@:[cA:mM?IQB&e3!fup3!J1rRMZG)5o:="
KEY2 = "Fr.eMyb-G4Pbr0zsUq0MHRiLE)5z1CJqMUWCP0I)"


@pytest.mark.parametrize(
    "text, path, reason",
    [
        ("robots: [pr2]", "robots", "must map each robot name"),
        ("team: {}", "", "one key, 'robots'"),
        ("robots: {pr2: {host: a, port: 1}}", "robots.pr2", "missing public_key"),
        (f"robots: {{pr2: {{host: a, port: 1, public_key: '{KEY}', colour: red}}}}", "robots.pr2.colour",
         "unknown field"),
        (f"robots: {{pr2: {{host: a, port: 99999, public_key: '{KEY}'}}}}", "robots.pr2", "not in 1..65535"),
        (f"robots: {{'pr 2': {{host: a, port: 1, public_key: '{KEY}'}}}}", "robots.pr 2", "robot name"),
        ("robots: {pr2: {host: a, port: 1, public_key: short}}", "robots.pr2.public_key", "40 Z85 characters"),
        (f"robots: {{pr2: {{host: a, port: 1, public_key: '{KEY}'}}, baxter: {{host: a, port: 1, "
         f"public_key: '{KEY2}'}}}}", "robots.baxter", "listens on a:1 like pr2"),
        (f"robots: {{pr2: {{host: a, port: 1, public_key: '{KEY}'}}, baxter: {{host: b, port: 1, "
         f"public_key: '{KEY}'}}}}", "robots.baxter.public_key", "the same key as pr2's"),
        ("robots: {pr2: [", "", "not YAML"),
    ],
)
def test_team_file_errors(tmp_path, text, path, reason):
    file = tmp_path / "team.yaml"
    file.write_text(text)
    with pytest.raises(InputError) as err:
        load_team(file)
    assert (err.value.file, err.value.path) == (str(file), path)
    assert reason in err.value.reason
