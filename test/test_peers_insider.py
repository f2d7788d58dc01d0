"""Peers that hold a team key and misuse it, or that should be refused: real ZeroMQ, real CURVE keys.

What must hold whatever a connection does: it speaks only for the robot whose key it proved; it cannot
take over or silence another connection (not even one of the same robot); and nothing it sends can
crash the receiving process. The attackers here are raw ZeroMQ sockets driven by the test, holding a
key made by ``write_team`` (the code behind ``make_team_keys``), as a stolen key file would be used.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import textwrap
import threading
import time

import pytest
import zmq

from multi_robot_task_tree.peers.team import curve_for, load_key_pair, load_team, write_team
from multi_robot_task_tree.peers.transport import Endpoint, PeerTransport, free_ports
from multi_robot_task_tree.peers.wire import WIRE_VERSION, encode

pytestmark = pytest.mark.slow  # real ZeroMQ links and impostors

LINK_UP_S = 5.0


@pytest.fixture
def keys(tmp_path):
    """A team of pr2 and baxter on free ports: the team, and the key directory."""
    ports = free_ports(2)
    write_team(tmp_path, [Endpoint("pr2", "127.0.0.1", ports[0]), Endpoint("baxter", "127.0.0.1", ports[1])])
    return load_team(tmp_path / "team.yaml"), tmp_path


def transport(team, robot: str) -> PeerTransport:
    return PeerTransport(team.member(robot).endpoint, team.peers_of(robot), curve=curve_for(team, robot))


class Attacker:
    """Raw DEALERs holding ``robot``'s key pair, connected to ``target``'s ROUTER, in a thread of their own."""

    def __init__(self, team, key_dir, robot: str, target: str):
        self.url = team.member(target).endpoint.url
        self.server_key = team.public_keys[target]
        self.public, self.secret = load_key_pair(key_dir / f"{robot}.key_secret")
        self.context = zmq.Context()
        self.stop = threading.Event()
        self.sent = 0
        self.connections = 0
        self._thread: threading.Thread | None = None

    def socket(self, routing_id: bytes | None) -> zmq.Socket:
        sock = self.context.socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.SNDHWM, 100_000)
        if routing_id is not None:
            sock.setsockopt(zmq.ROUTING_ID, routing_id)
        sock.curve_serverkey, sock.curve_publickey, sock.curve_secretkey = self.server_key, self.public, self.secret
        sock.connect(self.url)
        self.connections += 1
        return sock

    def run(self, body) -> None:
        self._thread = threading.Thread(target=body, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self.stop.set()
        if self._thread is not None:
            self._thread.join(10)
        self.context.term()


def numbered(n: int) -> dict:
    return {"type": "release", "node": "0.1", "claim": n}


def send_paced(sender: PeerTransport, receiver: PeerTransport, count: int, period_s: float) -> list[dict]:
    """``sender`` sends ``count`` numbered messages, one per ``period_s``; ``receiver`` polls meanwhile."""
    received: list[dict] = []
    for n in range(count):
        sender.send(numbered(n), to=receiver.me.robot)
        deadline = time.monotonic() + period_s
        while (left := deadline - time.monotonic()) > 0:
            received += receiver.poll(left)
    deadline = time.monotonic() + 2.0
    while len(received) < count and time.monotonic() < deadline:
        received += receiver.poll(0.05)
    return received


def test_a_teammates_key_with_another_robots_routing_id_cannot_take_over_its_link(keys):
    """pr2's key, routing id 'baxter', at pr2's ROUTER: baxter's own link must not notice."""
    team, key_dir = keys
    pr2, baxter = transport(team, "pr2"), transport(team, "baxter")
    attacker = Attacker(team, key_dir, "pr2", "pr2")
    try:
        assert pr2.wait_connected(LINK_UP_S) and baxter.wait_connected(LINK_UP_S)

        def spoof():  # reconnect every 60 ms as 'baxter', saying it is baxter
            while not attacker.stop.is_set():
                sock = attacker.socket(b"baxter")
                for seq in range(20):
                    msg = {"v": WIRE_VERSION, "type": "done", "robot": "baxter", "seq": seq, "time": 1.0, "node": "0.1",
                           "claim": 1}
                    sock.send(json.dumps(msg).encode(), zmq.NOBLOCK)
                    attacker.sent += 1
                time.sleep(0.06)
                sock.close(linger=0)

        attacker.run(spoof)
        received = send_paced(baxter, pr2, 150, 0.01)
    finally:
        attacker.close()
        pr2.close()
        baxter.close()
    assert attacker.connections > 5 and attacker.sent > 100
    # Every message of the real baxter arrived, in order, none of the attacker's did.
    assert [(m["type"], m["claim"]) for m in received] == [("release", n) for n in range(150)]
    assert baxter.stats.send_dropped == 0
    assert pr2.stats.spoofed >= 1  # pr2's key saying it is baxter


@pytest.mark.parametrize("routing_id", [b"pr2", None], ids=["id pr2", "no id"])
def test_silent_connections_with_a_robots_key_do_not_silence_its_real_link(keys, routing_id):
    """pr2's key at baxter's ROUTER, saying nothing, reconnecting every 60 ms: pr2's messages all arrive."""
    team, key_dir = keys
    pr2, baxter = transport(team, "pr2"), transport(team, "baxter")
    attacker = Attacker(team, key_dir, "pr2", "baxter")
    try:
        assert pr2.wait_connected(LINK_UP_S) and baxter.wait_connected(LINK_UP_S)

        def hold():
            held = [attacker.socket(routing_id)]  # one held for the whole test
            while not attacker.stop.is_set():
                sock = attacker.socket(routing_id)
                time.sleep(0.06)
                sock.close(linger=0)
            held[0].close(linger=0)

        attacker.run(hold)
        received = send_paced(pr2, baxter, 150, 0.01)
    finally:
        attacker.close()
        pr2.close()
        baxter.close()
    assert attacker.connections > 5
    assert [m["claim"] for m in received] == list(range(150))
    assert pr2.stats.send_dropped == 0


def test_a_restarted_robot_gets_its_link_back_while_an_impostor_holds_a_connection(keys):
    """A live connection with pr2's key must not lock out pr2's next incarnation."""
    team, key_dir = keys
    baxter = transport(team, "baxter")
    attacker = Attacker(team, key_dir, "pr2", "baxter")
    pr2 = None
    try:
        held = attacker.socket(b"pr2")
        time.sleep(0.3)  # the impostor's connection is up first
        pr2 = transport(team, "pr2")
        assert pr2.wait_connected(LINK_UP_S)
        received = send_paced(pr2, baxter, 20, 0.01)
        held.close(linger=0)
    finally:
        attacker.close()
        baxter.close()
        if pr2 is not None:
            pr2.close()
    assert [m["claim"] for m in received] == list(range(20))


VICTIM = textwrap.dedent("""
    import sys, time
    from multi_robot_task_tree.peers.team import load_team, curve_for
    from multi_robot_task_tree.peers.transport import PeerTransport
    team = load_team(sys.argv[1])
    link = PeerTransport(team.member("baxter").endpoint, team.peers_of("baxter"), curve=curve_for(team, "baxter"))
    print("up", flush=True)
    sys.stdin.readline()   # a loop that does not read for a while (a long step, a slow machine)
    time.sleep(float(sys.argv[2]))
    got, end = 0, time.monotonic() + 3.0
    while time.monotonic() < end:
        got += len(link.poll(0.05))
    link.close()
    print("received", got, "restarts", link.stats.receiver_restarts, flush=True)
""")


@pytest.mark.timeout(120)
def test_forged_dones_from_a_connection_that_then_vanishes_do_not_abort_the_receiver(keys):
    """The libzmq abort: a connection whose queue is full (input stopped) is reset, then the engine writes.

    libzmq 4.3.5 marks such an engine as failed (``_io_error``) when the reset arrives while its input is
    stopped, and then asserts ``!_io_error`` in ``out_event`` the next time it writes: the ZMTP
    heartbeat timer of the receiving socket was that next write. Here the receiver does not read for a
    few seconds while pr2's key sends thousands of forged 'done' messages and disappears.
    """
    team, key_dir = keys
    victim = subprocess.Popen([sys.executable, "-c", VICTIM, str(key_dir / "team.yaml"), "3.5"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert victim.stdout.readline().strip() == "up"
        attacker = Attacker(team, key_dir, "pr2", "baxter")
        sock = attacker.socket(b"pr2")
        time.sleep(0.3)
        sent = 0
        for seq in range(5000):
            msg = {"v": WIRE_VERSION, "type": "done", "robot": "pr2", "seq": seq, "time": 1.0, "node": f"0.{seq % 9}",
                   "claim": 1}
            try:
                sock.send(encode(msg), zmq.NOBLOCK)
                sent += 1
            except zmq.Again:
                pass
        victim.stdin.write("go\n")
        victim.stdin.flush()
        time.sleep(0.5)
        sock.close(linger=0)
        attacker.close()
        out, err = victim.communicate(timeout=60)
    finally:
        if victim.poll() is None:
            victim.kill()
    assert sent > 1000
    assert victim.returncode == 0, f"receiver died with {victim.returncode}: {err[-500:]}"
    assert "Assertion failed" not in err
    assert int(out.split()[1]) > 0  # and it went on reading what had been queued


PINGING_ATTACKER = textwrap.dedent("""
    import os, sys, time, zmq
    from multi_robot_task_tree.peers.team import load_team, load_key_pair
    from multi_robot_task_tree.peers.wire import WIRE_VERSION, encode
    team = load_team(sys.argv[1])
    public, secret = load_key_pair(sys.argv[2])
    sock = zmq.Context().socket(zmq.DEALER)
    sock.setsockopt(zmq.HEARTBEAT_IVL, 1)  # a ZMTP PING every millisecond, among the messages
    sock.setsockopt(zmq.SNDHWM, 100000)
    sock.curve_serverkey, sock.curve_publickey, sock.curve_secretkey = team.public_keys["baxter"], public, secret
    sock.connect(team.member("baxter").endpoint.url)
    time.sleep(0.3)
    for seq in range(3000):
        msg = {"v": WIRE_VERSION, "type": "done", "robot": "pr2", "seq": seq, "time": 1.0, "node": "0.1", "claim": 1}
        try:
            sock.send(encode(msg), zmq.NOBLOCK)
        except zmq.Again:
            time.sleep(0.0001)
    time.sleep(0.5)
    os._exit(0)  # gone at once, with whatever it had not read: the kernel resets the connection
""")


@pytest.mark.timeout(300)
def test_a_robot_survives_the_abort_that_a_pinging_sender_can_still_cause_in_libzmq(keys):
    """The second way into the same assertion, which no socket option closes (see peers/inbox.py).

    A sender that sends ZMTP PINGs among its messages, fills the queue and resets the connection makes
    the receiving engine answer a PING after it marked itself failed: libzmq aborts the process that
    reads the socket (3 of 10 tries of this test before the reading moved into a process of its own, 2
    of 10 receive processes after). The robot's
    transport must survive it: its receive process may die and be replaced, the robot goes on.
    """
    team, key_dir = keys
    restarts, tries = 0, 10
    for _ in range(tries):
        victim = subprocess.Popen([sys.executable, "-c", VICTIM, str(key_dir / "team.yaml"), "1.5"],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        attacker = None
        try:
            assert victim.stdout.readline().strip() == "up"
            attacker = subprocess.Popen([sys.executable, "-c", PINGING_ATTACKER, str(key_dir / "team.yaml"),
                                         str(key_dir / "pr2.key_secret")])
            time.sleep(0.2)
            victim.stdin.write("go\n")  # it reads again 1.5 s later, once the attacker is gone
            victim.stdin.flush()
            assert attacker.wait(timeout=60) == 0
            out, err = victim.communicate(timeout=60)
        finally:
            for proc in (victim, attacker):
                if proc is not None and proc.poll() is None:
                    proc.kill()
        assert victim.returncode == 0, f"the robot's process died with {victim.returncode}: {err[-500:]}"
        assert "Assertion failed" not in err or "receive process died" in err
        restarts += int(out.split()[-1])
    print(f"\nreceive process restarted {restarts} times in {tries} tries")


@pytest.mark.parametrize("how", ["plain", "unknown key"])
def test_refused_connections_are_counted_and_logged(keys, caplog, how):
    team, _ = keys
    caplog.set_level(logging.WARNING, logger="multi_robot_task_tree.peers")
    baxter = transport(team, "baxter")
    try:
        with zmq.Context() as context:
            for _ in range(3):
                sock = context.socket(zmq.DEALER)
                sock.setsockopt(zmq.LINGER, 0)
                if how == "unknown key":
                    public, secret = zmq.curve_keypair()
                    sock.curve_serverkey, sock.curve_publickey, sock.curve_secretkey = (
                        team.public_keys["baxter"], public, secret)
                sock.connect(baxter.me.url)
                sock.send(b"hello?")
                deadline = time.monotonic() + LINK_UP_S
                before = baxter.stats.auth_refused
                while baxter.stats.auth_refused == before and time.monotonic() < deadline:
                    assert baxter.poll(0.05) == []
                sock.close(linger=0)
        assert baxter.stats.auth_refused >= 3
        assert baxter.stats.messages_received == 0 and baxter.stats.bytes_received == 0
    finally:
        baxter.close()
    lines = [r.getMessage() for r in caplog.records if "refused a connection" in r.getMessage()]
    assert lines, "a refused connection is logged"
    assert ("not CURVE" if how == "plain" else "not on the team") in " ".join(lines)
