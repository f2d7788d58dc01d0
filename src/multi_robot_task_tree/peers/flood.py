"""A hostile sender, for the tests and the fault campaign: one connection that floods a robot's ROUTER.

It holds a team key (``--as ROBOT``: that robot's secret key file next to the team file, as a stolen
key would be used) or none (``--plain``), and sends for ``--seconds`` as fast as ZeroMQ takes it:

* ``junk``: invalid frames of ``--size`` bytes (not JSON);
* ``costly``: invalid frames that are as dear to refuse as a frame can be (a 60 KB digest whose last
  of some 4,000 entries is wrong), each on a new connection, so that no connection is ignored for having
  sent one;
* ``spoof``: well-formed messages in another robot's name (``--name``), with a routing id of that name;
* ``done``: well-formed ``done`` messages for node ids ``0`` .. ``0.N.N`` in the key's own robot's name;
* ``silent``: connections that say nothing, one after another (``--reconnect-s`` apart), named ``--name``.

    python -m multi_robot_task_tree.peers.flood --team-file keys/team.yaml --as pr2 --target baxter \\
        --kind junk --size 60000 --seconds 10

Prints one JSON line: what it sent. It is a test tool; robots never run it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass

import zmq

from ..errors import InputError, exit_on_input_error
from .team import SECRET_SUFFIX, load_key_pair, load_team
from .wire import WIRE_VERSION, encode

KINDS = ("junk", "costly", "spoof", "done", "silent")


def connect(context: zmq.Context, url: str, curve: tuple[bytes, bytes, bytes] | None,
            routing_id: bytes | None) -> zmq.Socket:
    sock = context.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.SNDHWM, 1000)
    if routing_id:
        sock.setsockopt(zmq.ROUTING_ID, routing_id)
    if curve is not None:
        sock.curve_serverkey, sock.curve_publickey, sock.curve_secretkey = curve
    sock.connect(url)
    return sock


def node_ids(depth: int = 3, width: int = 8) -> list[str]:
    """Every dotted pre-order id a tree of this shape could have (covers the campaign's trees)."""
    ids, level = ["0"], ["0"]
    for _ in range(depth - 1):
        level = [f"{parent}.{i}" for parent in level for i in range(width)]
        ids += level
    return ids


def costly_frame(robot: str) -> bytes:
    """A digest that checks out until its very last entry (about 60 KB): the dearest frame to refuse."""
    entry = ["0.1.2", robot]
    done = [entry] * (60_000 // len(json.dumps(entry, separators=(",", ":")))) + [["0.1", 5]]
    return json.dumps({"v": WIRE_VERSION, "type": "digest", "robot": robot, "seq": 0, "time": 0.0, "done": done, "held": [],
                       "last_claim": 0, "tree": "ab"}, separators=(",", ":")).encode()


@dataclass
class _Sent:
    """What an attack did: frames queued, frames ZeroMQ refused to queue, connections opened."""

    sent: int = 0
    refused: int = 0
    connections: int = 0


def flood(url: str, curve: tuple[bytes, bytes, bytes] | None, kind: str, seconds: float, *, robot: str = "",
          name: str = "", size: int = 60_000, reconnect_s: float = 0.06, rate: float = 0.0) -> dict:
    """Send for ``seconds`` (at most ``rate`` frames per second; 0: as fast as ZeroMQ takes them);
    returns counts of what was sent and what ZeroMQ refused to queue."""
    context = zmq.Context()
    counts = _Sent()
    deadline = time.monotonic() + seconds
    try:
        if kind == "costly":
            _costly(context, url, curve, costly_frame(robot or "pr2"), rate, deadline, counts)
        elif kind == "silent":
            _silent(context, url, curve, name, reconnect_s, deadline, counts)
        else:
            sock = connect(context, url, curve, name.encode() if kind == "spoof" and name else None)
            counts.connections = 1
            _stream(sock, _frames(kind, robot, name, size), rate, deadline, counts)
            sock.close(linger=0)
    finally:
        context.term()
    return {"kind": kind, "sent": counts.sent, "not_queued": counts.refused, "connections": counts.connections,
            "seconds": seconds}


def _costly(context: zmq.Context, url: str, curve: tuple[bytes, bytes, bytes] | None, frame: bytes, rate: float,
            deadline: float, counts: _Sent) -> None:
    """The dearest frame, each on a new connection (``rate`` connections per second, 200 unless told),
    each connection closed a second later, when its frame has gone."""
    open_socks: list[tuple[float, zmq.Socket]] = []
    while time.monotonic() < deadline:
        sock = connect(context, url, curve, None)
        sock.send(frame, copy=False)
        counts.sent += 1
        counts.connections += 1
        open_socks.append((time.monotonic(), sock))
        while open_socks and time.monotonic() - open_socks[0][0] > 1.0:
            open_socks.pop(0)[1].close(linger=0)
        time.sleep(1.0 / (rate or 200.0))
    for _, sock in open_socks:
        sock.close(linger=0)


def _silent(context: zmq.Context, url: str, curve: tuple[bytes, bytes, bytes] | None, name: str,
            reconnect_s: float, deadline: float, counts: _Sent) -> None:
    """Connections that say nothing, named ``name``, one after another."""
    while time.monotonic() < deadline:
        sock = connect(context, url, curve, name.encode() or None)
        counts.connections += 1
        time.sleep(reconnect_s)
        sock.close(linger=0)


def _frames(kind: str, robot: str, name: str, size: int) -> list[bytes]:
    """junk: one random frame of ``size`` bytes; spoof: releases in ``name``'s name; done: dones in the
    key's own robot's name, one per node id a tree could have."""
    if kind == "junk":
        return [os.urandom(size)]
    sender = name if kind == "spoof" else robot
    mtype = "release" if kind == "spoof" else "done"
    return [encode({"v": WIRE_VERSION, "type": mtype, "robot": sender, "seq": seq, "time": 0.0, "node": node,
                    "claim": 1}) for seq, node in enumerate(node_ids())]


def _stream(sock: zmq.Socket, frames: list[bytes], rate: float, deadline: float, counts: _Sent) -> None:
    """``frames`` in turn on one connection until ``deadline``, in batches, at most ``rate`` a second."""
    seq = 0
    batch = 100 if rate <= 0 else max(1, int(rate / 100))
    started = time.monotonic()
    while time.monotonic() < deadline:
        if rate > 0 and (ahead := seq / rate - (time.monotonic() - started)) > 0:
            time.sleep(ahead)
        for _ in range(batch):
            try:
                sock.send(frames[seq % len(frames)], zmq.NOBLOCK, copy=False)
                counts.sent += 1
            except zmq.Again:
                counts.refused += 1
                time.sleep(0.0005)
            seq += 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="flood", description=__doc__.split("\n\n")[0])
    parser.add_argument("--team-file", required=True, help="the team file (keys next to it)")
    parser.add_argument("--target", required=True, help="the robot whose ROUTER is flooded")
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--as", dest="robot", help="use this robot's secret key (next to the team file)")
    who.add_argument("--plain", action="store_true", help="no CURVE (for a plain team)")
    parser.add_argument("--kind", choices=KINDS, default="junk")
    parser.add_argument("--name", default="", help="spoof/silent: the robot name claimed")
    parser.add_argument("--size", type=int, default=60_000, help="junk: bytes per frame (default 60000)")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--reconnect-s", type=float, default=0.06, help="silent: seconds between connections")
    parser.add_argument("--rate", type=float, default=0.0,
                        help="frames per second at most (default 0: as fast as ZeroMQ takes them)")
    parser.add_argument("--delay-s", type=float, default=0.0, help="wait this long before starting")
    args = parser.parse_args(argv)
    try:
        team = load_team(args.team_file)
        url = team.member(args.target).endpoint.url
        curve = None
        if not args.plain:
            team.member(args.robot)
            key_file = os.path.join(os.path.dirname(os.path.abspath(args.team_file)), args.robot + SECRET_SUFFIX)
            public, secret = load_key_pair(key_file)
            curve = (team.public_keys[args.target], public, secret)
    except InputError as err:
        exit_on_input_error(err, parser.prog)
    time.sleep(max(0.0, args.delay_s))
    result = flood(url, curve, args.kind, args.seconds, robot=args.robot or "", name=args.name, size=args.size,
                   reconnect_s=args.reconnect_s, rate=args.rate)
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
