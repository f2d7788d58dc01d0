"""A flood from one connection must not starve the receiving robot's loop, its memory or a teammate's link.

Three processes: the receiving robot (baxter: a loop at 50 Hz shaped like ``Controller.run``, reading
its transport), the flooder (``peers/flood.py``, one connection, for a few seconds) and, in the test
process, pr2 sending baxter a numbered message every 0.25 s, as its heartbeats would go.

What is asserted is structure: every one of pr2's messages arrived, in order, and the flood was seen
and dropped. What is printed is the benchmark figure: baxter's loop period, the RSS of its process and
its receive process together before and during the flood, and the CPU time of each (a loaded machine
changes the figures, not the outcome).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import textwrap
import time

import pytest

from multi_robot_task_tree.peers.team import curve_for, load_team, write_team
from multi_robot_task_tree.peers.transport import Endpoint, PeerTransport, free_ports

pytestmark = pytest.mark.slow  # real ZeroMQ floods

FLOOD_S = float(os.environ.get("MRTT_FLOOD_S", "4"))  # 10 for the figure in docs/wire.md
QUIET_S = 2.0
LOOP_HZ = 50.0

RECEIVER = textwrap.dedent("""
    import json, os, sys, time
    from multi_robot_task_tree.peers.team import load_team, curve_for
    from multi_robot_task_tree.peers.transport import PeerTransport
    team_file, plain, seconds, hz = sys.argv[1], sys.argv[2] == "plain", float(sys.argv[3]), float(sys.argv[4])
    team = load_team(team_file)
    link = PeerTransport(team.member("baxter").endpoint, team.peers_of("baxter"),
                         curve=None if plain else curve_for(team, "baxter"))
    def rss_mb():  # the robot's process and its receive process together
        total = 0
        for pid in ("self", str(link._receiver.proc.pid)):
            with open(f"/proc/{pid}/statm") as f:
                total += int(f.read().split()[1]) * 4096 / 1e6
        return total
    def receiver_cpu_s():
        with open(f"/proc/{link._receiver.proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    print("up", flush=True)
    sys.stdin.readline()
    heard, ticks, rss = [], [], []
    period, start = 1.0 / hz, time.monotonic()
    next_tick = start
    while (now := time.monotonic()) - start < seconds:
        ticks.append(now - start)
        if len(ticks) % int(hz) == 0:
            rss.append((now - start, rss_mb()))
        heard += [(time.monotonic() - start, m["claim"]) for m in link.poll(0.0) if m["robot"] == "pr2"]
        next_tick += period
        while (remaining := next_tick - time.monotonic()) > 0:
            heard += [(time.monotonic() - start, m["claim"]) for m in link.poll(remaining) if m["robot"] == "pr2"]
        if time.monotonic() - next_tick > period:
            next_tick = time.monotonic()
    stats = {k: v for k, v in vars(link.stats).items() if isinstance(v, int)}
    cpu = {"robot": time.process_time(), "receiver": receiver_cpu_s()}
    link.close()
    print(json.dumps({"heard": heard, "ticks": ticks, "rss": rss, "stats": stats, "cpu_s": cpu}), flush=True)
""")


def periods_ms(ticks: list[float], since: float, until: float) -> list[float]:
    return [1000 * (b - a) for a, b in zip(ticks, ticks[1:], strict=False) if since <= a < until]


def summary(values: list[float]) -> str:
    ordered = sorted(values)
    p99 = ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
    return f"median {statistics.median(ordered):.1f} p99 {p99:.1f} max {ordered[-1]:.1f} ms"


@pytest.mark.timeout(180)
@pytest.mark.parametrize("case", [
    ("junk", "pr2", 60_000),  # 60 KB invalid frames with pr2's own key
    ("done", "youbot", 0),  # well-formed 'done' messages, as fast as they go, with youbot's key
    ("costly", "youbot", 0),  # the dearest invalid frames, each on a new connection, with youbot's key
    ("junk", "plain", 60_000),  # plain links: any local process
], ids=["junk with pr2's key", "valid dones with youbot's key", "costly junk with youbot's key",
        "junk on plain links"])
def test_a_flood_from_one_connection_leaves_a_teammates_messages_and_the_loop_alone(tmp_path, case):
    kind, key, size = case
    plain = key == "plain"
    ports = free_ports(3)
    team_endpoints = [Endpoint(n, "127.0.0.1", p) for n, p in zip(("pr2", "baxter", "youbot"), ports, strict=True)]
    write_team(tmp_path, team_endpoints)
    team = load_team(tmp_path / "team.yaml")
    total_s = QUIET_S + FLOOD_S + 1.0
    receiver = subprocess.Popen([sys.executable, "-c", RECEIVER, str(tmp_path / "team.yaml"),
                                 "plain" if plain else "curve", str(total_s), str(LOOP_HZ)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    pr2 = PeerTransport(team_endpoints[0], team.peers_of("pr2"), curve=None if plain else curve_for(team, "pr2"))
    flooder = None
    try:
        assert receiver.stdout.readline().strip() == "up"
        assert pr2.wait_connected(5.0, ["baxter"])
        receiver.stdin.write("go\n")
        receiver.stdin.flush()
        started = time.monotonic()
        flood_cmd = [sys.executable, "-m", "multi_robot_task_tree.peers.flood", "--team-file",
                     str(tmp_path / "team.yaml"), "--target", "baxter", "--kind", kind, "--size", str(size),
                     "--seconds", str(FLOOD_S), "--delay-s", str(QUIET_S - 0.3)]
        flood_cmd += ["--plain"] if plain else ["--as", key]
        flooder = subprocess.Popen(flood_cmd, stdout=subprocess.PIPE, text=True)
        n = 0
        while time.monotonic() - started < total_s - 0.5:
            pr2.send({"type": "release", "node": "0.1", "claim": n}, to="baxter")
            n += 1
            time.sleep(0.25)
        flood = json.loads(flooder.communicate(timeout=60)[0])
        out = json.loads(receiver.communicate(timeout=60)[0].splitlines()[-1])
    finally:
        pr2.close()
        for proc in (receiver, flooder):
            if proc is not None and proc.poll() is None:
                proc.kill()
    assert receiver.returncode == 0
    stats = out["stats"]
    quiet = periods_ms(out["ticks"], 0.2, QUIET_S - 0.3)
    flooded = periods_ms(out["ticks"], QUIET_S, QUIET_S + FLOOD_S)
    rss_quiet = [mb for t, mb in out["rss"] if t < QUIET_S]
    rss_flood = [mb for t, mb in out["rss"] if QUIET_S <= t]
    gaps = [b[0] - a[0] for a, b in zip(out["heard"], out["heard"][1:], strict=False)]
    print(f"\n[flood {kind} {key}] {flood['sent']} frames in {FLOOD_S:g} s, load {os.getloadavg()[0]:.2f}; "
          f"loop at {LOOP_HZ:g} Hz: quiet {summary(quiet)}; flooded {summary(flooded)}; "
          f"RSS quiet {max(rss_quiet):.1f} MB, flooded max {max(rss_flood):.1f} MB; "
          f"pr2 heard every {summary([1000 * g for g in gaps])}; CPU: robot {out['cpu_s']['robot']:.2f} s, "
          f"receive process {out['cpu_s']['receiver']:.2f} s; {stats}")
    # Every message of pr2 arrived, in order: the flood crowded nothing out.
    assert [claim for _, claim in out["heard"]] == list(range(n))
    assert flood["sent"] > (100 if kind == "costly" else 1000)
    assert stats["malformed"] + stats["over_budget"] + stats["bad_connection"] > 0
    assert flood["connections"] > (100 if kind == "costly" else 0)
    if kind == "junk":
        assert stats["malformed"] == 1  # decoded once; the connection was ignored from then on
        assert stats["messages_received"] == n
    elif kind == "done":  # youbot's dones are youbot's to send: accepted up to its budget, the rest dropped unread
        assert stats["over_budget"] > 0 and stats["messages_received"] > n
    else:  # each connection's one frame is decoded only while youbot's key has decoding time left
        assert stats["over_budget"] > 0 and stats["messages_received"] == n
    assert len(flooded) > 0.5 * FLOOD_S * LOOP_HZ  # the loop went on cycling through the flood
