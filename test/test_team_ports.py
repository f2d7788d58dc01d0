"""A robot whose drawn port another process took before it bound it: found, moved, the run goes on.

Ports are drawn free, and another suite on the machine may take one in the moment before the robot
binds it. Here the test is that other suite: it hooks the port source the launcher uses and listens on
a port the launcher is about to hand out. The robot process exits with EXIT_ENDPOINT_TAKEN, the
launcher gives it a new port in the team file, the teammates redial it there, and the run completes.
All of it through real processes and real sockets.
"""

from __future__ import annotations

import logging
import socket
import sys
from pathlib import Path

import pytest
from test_peers_wire import EXAMPLES

from multi_robot_task_tree.apps.kinematic_robot import EXIT_ENDPOINT_TAKEN
from multi_robot_task_tree.apps.team import PORT_RETRIES, Member, kinematic_run, launch
from multi_robot_task_tree.peers.team import TeamFileWatch, load_team, move_member, write_team
from multi_robot_task_tree.peers.transport import Endpoint, EndpointTaken, PeerTransport, free_ports
from multi_robot_task_tree.robot.clocks import ScaledClock

pytestmark = pytest.mark.slow  # robot processes, real sockets

ROOT = Path(__file__).resolve().parents[1]
TASK, SCENARIO = str(ROOT / "config/tasks/then.yaml"), str(ROOT / "config/scenarios/simple_1.yaml")


class TakenPorts:
    """A port source that, on its ``take``-th draw, listens on the first port it hands out itself."""

    def __init__(self, take: set[int]):
        self.take, self.draws, self.held = take, [], []

    def __call__(self, n: int, host: str) -> list[int]:
        ports = free_ports(n, host)
        self.draws.append(ports)
        if len(self.draws) in self.take:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.bind((host, ports[0]))
            sock.listen()
            self.held.append(sock)
        return ports

    def close(self) -> None:
        for sock in self.held:
            sock.close()


@pytest.mark.parametrize("plain", [False, True], ids=["curve", "plain"])
def test_a_robot_whose_port_was_taken_runs_on_a_new_one_and_the_run_completes(plain, caplog):
    ports = TakenPorts(take={1})  # the team's own draw: pr2's port is taken before pr2 binds it
    caplog.set_level(logging.WARNING, logger="multi_robot_task_tree.team")
    try:
        run = kinematic_run(TASK, SCENARIO, real_time_factor=8.0, timeout=60.0, plain=plain, ports=ports)
    finally:
        ports.close()
    assert run["completed"] and run["violations"] == [], run["violations"]
    taken, new = ports.draws[0][0], ports.draws[1][0]
    assert len(ports.draws) == 2 and new != taken  # one new port, for pr2 alone
    assert f"robot pr2 could not listen on 127.0.0.1:{taken}" in caplog.text
    assert f"starting it again on 127.0.0.1:{new}" in caplog.text
    # pr2 heard its teammate: baxter redialled it on its new port (it sends nothing to pr2 otherwise).
    received = run["robot_stats"]["pr2"]["transport"]["received_by_type"]
    assert received.get("digest", 0) > 0 and received.get("grant", 0) + received.get("deny", 0) > 0, received
    assert {e["robot"] for e in run["executions"]} <= {"pr2", "baxter"} and len(run["executions"]) == 4


def test_a_robot_whose_ports_are_all_taken_is_given_up_with_a_clear_message(tmp_path, caplog):
    """Through the launcher alone: a process that always exits as a robot with a taken port does."""
    moves = []

    def move() -> tuple[Endpoint, Endpoint]:
        moves.append(1)
        return Endpoint("r1", "127.0.0.1", 20000 + len(moves)), Endpoint("r1", "127.0.0.1", 21000 + len(moves))

    member = Member("r1", [sys.executable, "-c", f"import sys; sys.exit({EXIT_ENDPOINT_TAKEN})"],
                    tmp_path / "r1.json", move=move)
    other = Member("r2", [sys.executable, "-c", "import sys; sys.exit(1)"], tmp_path / "r2.json", move=move)
    caplog.set_level(logging.WARNING, logger="multi_robot_task_tree.team")
    launch([member, other], ScaledClock(0.0, 1.0), deadline_s=30.0)
    assert member.moves == PORT_RETRIES and len(moves) == PORT_RETRIES  # then no more
    assert member.gave_up == (f"robot r1 never ran: every port it was given was held by another process "
                              f"({PORT_RETRIES + 1} tries)")
    assert member.gave_up in caplog.text
    assert other.moves == 0 and other.gave_up is None  # another exit status is not a taken port


def test_the_transport_says_its_port_is_taken():
    me, peer = (Endpoint(name, "127.0.0.1", port) for name, port in zip(("a", "b"), free_ports(2), strict=True))
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", me.port))
        sock.listen()
        with pytest.raises(EndpointTaken, match=f"cannot listen on tcp://127.0.0.1:{me.port}"):
            PeerTransport(me, [peer])


def test_a_teammate_moved_in_the_team_file_is_redialled(tmp_path):
    a, b, b_moved = (Endpoint(name, "127.0.0.1", port)
                     for name, port in zip(("a", "b", "b"), free_ports(3), strict=True))
    write_team(tmp_path, [a, b])
    team_file = tmp_path / "team.yaml"
    watch = TeamFileWatch(team_file, "a", [b], every_s=0.0)
    sender = PeerTransport(a, [b], moved=watch.moved)
    receiver = PeerTransport(b_moved, [a])  # b came up on another port than the one the file gave it
    try:
        assert move_member(team_file, b_moved) == b
        assert load_team(team_file).endpoints() == [a, b_moved]
        assert sender.wait_connected(0.1) is False  # nobody of ours listens on b's old port
        got = []
        for i in range(100):
            sender.poll(0.0)  # reads the moved endpoint and redials
            sender.send({"type": "hello", **EXAMPLES["hello"], "seq": i})
            got += receiver.poll(0.05)
            if got:
                break
        assert got and got[0]["robot"] == "a" and sender.peers == [b_moved]
        assert watch.moved() == []  # each change once
    finally:
        sender.close()
        receiver.close()
