"""Measure the peer links on loopback: message sizes, round-trip rate and one-way throughput.

Run: ``./rosenv python -m multi_robot_task_tree.peers.loopback_bench [--seconds 2] [--json out.json]``.
Both robots live in this one process (one thread), so the figures include both ends' Python work on one
core: a lower bound for two processes on two cores. The sizes are what ``docs/wire.md`` quotes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import zmq

from ..errors import InputError, exit_on_input_error
from ..tree.loader import load_task
from ..tree.nodes import NodeState
from . import wire
from .curve import CurveConfig
from .transport import Endpoint, PeerTransport, ReceiveLimits, free_ports
from .wire import WIRE_VERSION, encode

TASK = "config/tasks/tea_time.yaml"


def node_status(node_id: str) -> dict:
    return wire.node_status(node_id, NodeState(0.123456789, 1 / 3, owner="baxter"))


def message_sizes(node_ids: list[str], digest: str) -> dict[str, int]:
    common = {"v": WIRE_VERSION, "robot": "baxter", "seq": 123456, "time": time.time()}
    return {
        "claim": len(encode({**common, "type": "claim", "node": node_ids[-1], "claim": 42, "potential": 1 / 3})),
        "heartbeat": len(encode({**common, "type": "heartbeat", "tree": digest, "incarnation": 1712345678901,
                                 "busy": True, "complete": False, "formed": True})),
        f"states ({len(node_ids)} nodes)": len(encode({**common, "type": "states",
                                                       "nodes": [node_status(n) for n in node_ids]})),
    }


def round_trips(a: PeerTransport, b: PeerTransport, seconds: float, node: str) -> tuple[int, float]:
    """Ping-pong claim messages a -> b -> a for ``seconds``; returns (round trips, elapsed)."""
    claim = {"type": "claim", "node": node, "claim": 42, "potential": 1 / 3}
    count = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        a.send(claim)
        while not b.poll(1.0):
            pass
        b.send(claim)
        while not a.poll(1.0):
            pass
        count += 1
    return count, time.perf_counter() - started


def throughput(a: PeerTransport, b: PeerTransport, seconds: float, node: str) -> tuple[int, float]:
    """a sends claim messages as fast as b takes them (in windows of 100); returns (received, elapsed)."""
    claim = {"type": "claim", "node": node, "claim": 42, "potential": 1 / 3}
    received = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        for _ in range(100):
            a.send(claim)
        got = 0
        while got < 100:
            got += len(b.poll(1.0))
        received += got
    return received, time.perf_counter() - started


def measure(mode: str, seconds: float, node: str) -> dict[str, float] | None:
    port_a, port_b = free_ports(2)
    me_a, me_b = Endpoint("pr2", "127.0.0.1", port_a), Endpoint("baxter", "127.0.0.1", port_b)
    curves: list[CurveConfig | None] = [None, None]
    if mode == "curve":
        pairs = [zmq.curve_keypair(), zmq.curve_keypair()]
        team = {"pr2": pairs[0][0], "baxter": pairs[1][0]}
        curves = [CurveConfig(secret, public, team) for public, secret in pairs]
    unlimited = ReceiveLimits.unlimited()  # the sockets alone, not the flood limits
    with (PeerTransport(me_a, [me_b], curve=curves[0], limits=unlimited) as a,
          PeerTransport(me_b, [me_a], curve=curves[1], limits=unlimited) as b):
        if not (a.wait_connected(5.0) and b.wait_connected(5.0)):
            return None
        trips, trip_s = round_trips(a, b, seconds, node)
        sent, sent_s = throughput(a, b, seconds, node)
    return {"round_trips_per_s": trips / trip_s, "round_trip_ms": 1000 * trip_s / trips,
            "one_way_messages_per_s": sent / sent_s}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="loopback_bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="duration of each measurement (default 2)")
    parser.add_argument("--task", default=TASK, help=f"task tree whose node ids are used (default {TASK})")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    try:
        tree = load_task(args.task)
    except InputError as err:
        exit_on_input_error(err, parser.prog)
    node_ids = [node.id for node in tree.nodes]
    figures: dict = {"bytes": message_sizes(node_ids, tree.digest()), "seconds_each": args.seconds}
    for kind, size in figures["bytes"].items():
        print(f"{kind:>20}: {size:6d} bytes")
    for mode in ("plain", "curve"):
        measured = measure(mode, args.seconds, node_ids[-1])
        if measured is None:
            print("loopback_bench: links did not come up", file=sys.stderr)
            return 1
        figures[mode] = measured
        print(f"{mode:>5}: round trip (claim a->b->a) {measured['round_trips_per_s']:7.0f} /s "
              f"({measured['round_trip_ms']:.3f} ms each); one way {measured['one_way_messages_per_s']:7.0f} /s")
    if args.json:
        with open(args.json, "w") as out:
            json.dump(figures, out, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
