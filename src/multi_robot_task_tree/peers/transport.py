"""ZeroMQ links between the robots of a team.

Shape: every robot binds ONE ``ROUTER`` socket (its receive side) on the endpoint the configuration gives
it, and connects one ``DEALER`` per teammate to that teammate's ``ROUTER`` (its send side). The ROUTER
lives in a process of its own (:mod:`.inbox`: libzmq can be made to abort the process that reads it),
which passes on checked messages over a pipe and is restarted if it dies.

Who a message is from is decided by the key, never by the connection's name. With CURVE, ZeroMQ tags
every message with the robot whose key the connection proved (our ZAP handler's ``User-Id``), and a
message is accepted only if its ``robot`` field names that robot. Routing ids are not trusted for
anything: the DEALERs set none (the ROUTER gives each connection a fresh one of its own), the ROUTER
never hands a routing id over to a newer connection, so no connection, whatever key or name it
presents, can take over, close or silence another one, and a restarted robot's new connection simply
comes in beside whatever is still open. Without CURVE there is no identity at all (see docs/wire.md).

What the controller sees is only :meth:`PeerTransport.send` and :meth:`PeerTransport.poll`:

* ``send`` never blocks. A message to a peer whose link is not up (it has not started yet, it is
  restarting, the network is down) or whose queue is full is dropped and counted, not queued: links use
  ``ZMQ_IMMEDIATE``, so a late or restarted peer never receives a burst of stale state. What it missed
  it learns from the next hello, heartbeat or digest; the protocol above must tolerate loss anyway.
* ``poll`` returns what has arrived: only valid messages from teammates, decoded with :mod:`.wire`.
  Everything else is dropped and counted in :attr:`PeerTransport.stats`; a burst of bad input costs at
  most one log line per second per sender. The work is bounded (:class:`ReceiveLimits`): frames read
  per second, messages and decoding time per second per key, and a connection that sent one invalid
  frame is never decoded again. A flood from one connection therefore costs a bounded share of a core
  (in the receive process, not in the robot's loop) and a bounded amount of memory, and cannot crowd
  out another connection's messages (ZeroMQ reads the connections in turn).
"""

from __future__ import annotations

import errno
import heapq
import itertools
import json
import logging
import math
import os
import random
import re
import select
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import zmq
from zmq.utils.monitor import recv_monitor_message

from ..errors import InputError
from .curve import CurveConfig
from .faults import FaultConfig, FaultInjector
from .inbox import COUNTERS, LogThrottle, ReceiveLimits, config_for, tcp_options
from .wire import ROBOT_NAME, WIRE_VERSION, WireError, encode

__all__ = ["Endpoint", "EndpointTaken", "PeerTransport", "ReceiveLimits", "TransportError", "TransportStats",
           "free_ports"]

log = logging.getLogger("multi_robot_task_tree.peers")

SEND_HWM = 1000
"""Messages queued per peer before ``send`` drops (about a second of the busiest traffic we make)."""
RECONNECT_IVL_MS = 50
RECONNECT_IVL_MAX_MS = 500
"""A peer that starts late or restarts is connected to within about half a second."""
INBOX_START_S = 20.0  # the receive process binds within this (it imports zmq: well under a second)
INBOX_RETRY_S = 0.2  # a receive process that could not bind (its endpoint not free yet) is tried again
INBOX_STOP_S = 2.0
MONITOR_SWEEP_S = 0.1  # every link's socket events are read at least this often (link up/down: logs, connected_peers)

_HOST_CHARS = re.compile(r"[A-Za-z0-9_.:-]+")


class TransportError(RuntimeError):
    """The transport cannot run: e.g. its endpoint cannot be bound."""


class EndpointTaken(TransportError):
    """Another process listens on this robot's endpoint (EADDRINUSE): the port, not the robot, is at
    fault, and a launcher that drew the port may start the robot again on another (apps/team.py)."""


@dataclass(frozen=True)
class Endpoint:
    """Where a robot listens: its name and a host (IP address or resolvable name) and TCP port."""

    robot: str
    host: str
    port: int

    def __post_init__(self) -> None:
        if type(self.robot) is not str or not ROBOT_NAME.fullmatch(self.robot):
            raise InputError(None, "endpoint", f"robot name {self.robot!r} is not 1-32 characters [A-Za-z0-9_-]")
        if type(self.host) is not str or not _HOST_CHARS.fullmatch(self.host):
            raise InputError(None, "endpoint", f"host {self.host!r} is not an IP address or host name")
        if type(self.port) is not int or not 1 <= self.port <= 65535:
            raise InputError(None, "endpoint", f"port {self.port!r} is not in 1..65535")

    @classmethod
    def parse(cls, text: str, file: str | None = None, path: str = "endpoint") -> Endpoint:
        """Read ``robot@host:port`` (``pr2@10.0.0.5:5601``, ``baxter@baxter-pc:5602``, ``r1@[::1]:5601``)."""
        robot, at, address = text.partition("@")
        host, colon, port = address.rpartition(":")
        if not at or not colon or not robot or not host:
            raise InputError(file, path, f"{text!r} is not robot@host:port")
        if host.startswith("[") and host.endswith("]"):
            host = host[1:-1]
        if not port.isdigit():
            raise InputError(file, path, f"{text!r}: port {port!r} is not a number")
        try:
            return cls(robot, host, int(port))
        except InputError as err:
            raise InputError(file, path, f"{text!r}: {err.reason}") from None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"tcp://{host}:{self.port}"

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.robot}@{host}:{self.port}"


@dataclass
class TransportStats:
    """What went over the links, for tests, benchmarks and the robot's status line."""

    messages_sent: int = 0  # handed to ZeroMQ, counted once per destination peer
    bytes_sent: int = 0
    messages_received: int = 0  # valid messages returned by poll
    bytes_received: int = 0  # every frame read, valid or not
    malformed: int = 0  # not a valid wire message (see WireError)
    spoofed: int = 0  # valid, but its robot field is not the robot whose key sent it
    unknown_sender: int = 0  # valid, from a robot that is not on our team
    over_budget: int = 0  # dropped unread: its sender's key (or connection) was over its ReceiveLimits
    bad_connection: int = 0  # dropped unread: its connection had sent an invalid message before
    send_dropped: int = 0  # link not up, or its queue full
    sent_by_type: Counter[str] = field(default_factory=Counter)
    received_by_type: Counter[str] = field(default_factory=Counter)
    send_dropped_by_peer: Counter[str] = field(default_factory=Counter)
    auth_refused: int = 0  # inbound connections refused at the handshake: not a team key, not CURVE at all
    fault_dropped: int = 0  # fault injection: lost by chance or by a partition
    fault_duplicated: int = 0  # fault injection: extra copies
    fault_delayed: int = 0  # fault injection: copies held back
    receiver_restarts: int = 0  # the receive process died (a libzmq abort) and another took its place

    @property
    def rejected(self) -> int:
        """Everything that arrived and was not handed to the controller."""
        return self.malformed + self.spoofed + self.unknown_sender + self.over_budget + self.bad_connection


# Ports handed out come from below Linux's ephemeral range (32768-60999): a port the kernel picked
# for us is also one it may give to the next outgoing connection (a teammate's DEALER, say) before
# our robot binds it. Ports already handed out by this process are not handed out again.
_PORT_RANGE = (20000, 32000)
_handed_out: set[int] = set()
_port_rng = random.SystemRandom()  # not a seeded Random: forked workers would all draw the same ports


def free_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """``n`` distinct TCP ports that are free on ``host`` right now (for tests and launchers).

    Another process may still take one before the caller binds it; choosing at random outside the
    ephemeral range makes that rare.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    ports: list[int] = []
    for _ in range(20 * n + 100):
        if len(ports) == n:
            return ports
        port = _port_rng.randrange(*_PORT_RANGE)
        if port in _handed_out:
            continue
        with socket.socket(family, socket.SOCK_STREAM) as sock:
            try:
                sock.bind((host, port))
            except OSError:
                continue
        _handed_out.add(port)
        ports.append(port)
    raise TransportError(f"no {n} free ports found on {host} in {_PORT_RANGE[0]}-{_PORT_RANGE[1]}")


_LINK_EVENTS = (
    zmq.EVENT_HANDSHAKE_SUCCEEDED
    | zmq.EVENT_DISCONNECTED
    | zmq.EVENT_HANDSHAKE_FAILED_AUTH
    | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
    | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
)


class _Receiver:
    """The robot's end of its inbox process (:mod:`.inbox`): starts it, reads its lines, restarts it.

    The inbox binds the robot's endpoint and passes on only checked messages; if it dies (libzmq can be
    made to abort, see :mod:`.inbox`), a new one binds the same endpoint and the robot goes on.
    """

    def __init__(self, robot: str, config: dict[str, Any]):
        self.robot = robot
        self._config = (json.dumps(config) + "\n").encode()
        self._url = config["url"]
        self.counts: Counter[str] = Counter()  # this process's counters, as last reported
        self.earlier: Counter[str] = Counter()  # the sum over inboxes that died
        self.restarts = 0
        self._buffer = b""
        self._retry_at = 0.0
        self.proc: subprocess.Popen | None = None
        self._start(first=True)

    def _start(self, first: bool = False) -> None:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        # -S: no site scan (the parent's sys.path comes in PYTHONPATH), a quicker start.
        self.proc = subprocess.Popen([sys.executable, "-S", "-m", "multi_robot_task_tree.peers.inbox"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, close_fds=True,
                                     start_new_session=True)  # a Ctrl-C or a launcher's signal is the robot's
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(self._config)
        self.proc.stdin.flush()
        self._buffer = b""
        deadline = time.monotonic() + INBOX_START_S
        while True:  # its first line says whether it is listening
            for doc in self._lines(max(0.0, deadline - time.monotonic())):
                if "ready" in doc:
                    return
                if "error" in doc:
                    self._stop()
                    taken = doc.get("errno") == errno.EADDRINUSE
                    raise (EndpointTaken if taken else TransportError)(f"robot {self.robot} {doc['error']}")
                self._log(doc)
            if self.proc.poll() is not None or time.monotonic() > deadline:
                code = self.proc.poll()
                self._stop()
                raise TransportError(f"robot {self.robot}: its receive process did not start on {self._url} "
                                     f"({'exit code ' + str(code) if code is not None else 'no answer'})")

    def fileno(self) -> int:
        assert self.proc is not None and self.proc.stdout is not None
        return self.proc.stdout.fileno()

    def _lines(self, timeout_s: float = 0.0) -> list[dict[str, Any]]:
        """Whole lines the inbox has written so far (waiting up to ``timeout_s`` for the first bytes)."""
        fd = self.fileno()
        docs: list[dict[str, Any]] = []
        wait = timeout_s
        while select.select([fd], [], [], wait)[0]:
            wait = 0.0
            chunk = os.read(fd, 1 << 16)
            if not chunk:  # the inbox is gone
                if self._buffer:
                    docs += self._parse(self._buffer + b"\n")
                self._buffer = b""
                break
            self._buffer += chunk
            *whole, self._buffer = self._buffer.split(b"\n")
            for line in whole:
                docs += self._parse(line)
        return docs

    def _parse(self, line: bytes) -> list[dict[str, Any]]:
        try:
            return [json.loads(line)] if line.strip() else []
        except ValueError:  # a line cut short by the inbox's death
            return []

    def read(self, received: list[dict[str, Any]]) -> None:
        """Pass on what the inbox has checked; notice its death and start another."""
        if self.proc is None:
            if time.monotonic() >= self._retry_at:
                self._restart()
            return
        for doc in self._lines():
            if "m" in doc:
                received.extend(doc["m"])
            if "s" in doc:
                self.counts = Counter(doc["s"])
            if "log" in doc:
                self._log(doc)
        if self.proc.poll() is not None:
            code = self.proc.returncode
            how = f"signal {-code} ({signal.Signals(-code).name})" if code < 0 else f"exit code {code}"
            log.warning("robot %s: its receive process died (%s); starting another on %s", self.robot, how,
                        self._url)
            self.earlier += self.counts
            self.counts = Counter()
            self.restarts += 1
            self._stop()
            self._restart()

    def _restart(self) -> None:
        try:
            self._start()
        except TransportError as err:
            log.warning("%s; trying again in %.1f s", err, INBOX_RETRY_S)
            self.proc = None
            self._retry_at = time.monotonic() + INBOX_RETRY_S

    def _log(self, doc: dict[str, Any]) -> None:
        log.log(doc.get("level", logging.WARNING), "%s", doc["log"])

    def count(self, name: str) -> int:
        return self.earlier[name] + self.counts[name]

    def _stop(self) -> None:
        proc, self.proc = self.proc, None
        if proc is None:
            return
        for stream in (proc.stdin, proc.stdout):
            try:
                stream.close()  # its stdin's end ends it
            except (OSError, ValueError):
                pass
        try:
            proc.wait(timeout=INBOX_STOP_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def close(self) -> None:
        self._stop()


class _Link:
    """Our send side towards one teammate: a DEALER, its monitor, and whether the link is up."""

    def __init__(self, context: zmq.Context, me: Endpoint, peer: Endpoint, send_hwm: int,
                 setup: Callable[[zmq.Socket, Endpoint], None] | None):
        self.peer = peer
        self.up = False
        # No routing id: the receiver does not go by names (see the module docstring).
        self.dealer = context.socket(zmq.DEALER)
        tcp_options(self.dealer, ipv6=":" in peer.host)
        self.dealer.setsockopt(zmq.SNDHWM, send_hwm)
        self.dealer.setsockopt(zmq.IMMEDIATE, 1)
        self.dealer.setsockopt(zmq.RECONNECT_IVL, RECONNECT_IVL_MS)
        self.dealer.setsockopt(zmq.RECONNECT_IVL_MAX, RECONNECT_IVL_MAX_MS)
        # A teammate's ROUTER never sends: whatever comes back is refused small and never read.
        self.dealer.setsockopt(zmq.RCVHWM, 1)
        self.dealer.setsockopt(zmq.MAXMSGSIZE, 1024)
        if setup is not None:
            setup(self.dealer, peer)
        self.monitor = self.dealer.get_monitor_socket(_LINK_EVENTS)
        self.dealer.connect(peer.url)

    def close(self) -> None:
        self.dealer.disable_monitor()
        self.monitor.close(linger=0)
        self.dealer.close(linger=0)


def _team_of(me: Endpoint, peers: list[Endpoint], curve: CurveConfig | None) -> set[str]:
    """The teammates' names; InputError for ``me`` among its peers, a peer twice, or a peer without a key."""
    team = {peer.robot for peer in peers}
    if me.robot in team:
        raise InputError(None, "peers", f"robot {me.robot!r} is listed as its own peer")
    if len(team) != len(peers):
        names = [peer.robot for peer in peers]
        twice = sorted({name for name in names if names.count(name) > 1})
        raise InputError(None, "peers", f"robot {', '.join(twice)} listed more than once")
    if curve is not None:
        unknown = sorted(team - set(curve.team_public_keys))
        if unknown:
            raise InputError(None, "team", f"no public key for robot {', '.join(unknown)}")
    return team


class PeerTransport:
    """One robot's links to its teammates: ``send`` to them, ``poll`` what they sent.

    ``me`` is bound (its host is an IP address or a host name), every endpoint in ``peers`` is connected
    to. ``curve`` (a :class:`.curve.CurveConfig`) authenticates every link; ``fault`` (a
    :class:`.faults.FaultConfig`) injects loss, delay, duplication and partitions on the send side.
    ``clock`` stamps the ``time`` field of messages that do not carry one; ``limits`` bounds the work
    of the receive side (:class:`ReceiveLimits`). ``moved``, asked on every ``poll``, returns the
    teammates that listen somewhere else now (their new endpoints: :class:`.team.TeamFileWatch` reads
    them from the team file), and each is redialled (:meth:`redial`). Like a ZeroMQ socket, a transport
    belongs to one thread: call it from the controller's loop only.
    """

    def __init__(self, me: Endpoint, peers: list[Endpoint], *, curve: CurveConfig | None = None,
                 fault: FaultConfig | None = None, clock: Callable[[], float] = time.time,
                 send_hwm: int = SEND_HWM, limits: ReceiveLimits | None = None,
                 moved: Callable[[], list[Endpoint]] | None = None):
        self.me = me
        self.peers = list(peers)
        self._moved = moved
        self._send_hwm = send_hwm
        self.stats = TransportStats()
        self._links: dict[str, _Link] = {}
        self._closed = True  # until the sockets exist
        self._clock = clock
        self._seq = 0
        self._throttle = LogThrottle(log)
        self._faults = FaultInjector(fault, me.robot) if fault is not None and fault.enabled else None
        self._delayed: list[tuple[float, int, str, bytes, str]] = []  # (due, order, peer, data, type)
        self._order = itertools.count()
        self._team = _team_of(me, self.peers, curve)
        self._curve = curve
        self._closed = False
        self._context = zmq.Context()
        self._receiver: _Receiver | None = None
        try:
            config = config_for(me.robot, me.url, ":" in me.host, sorted(self._team), curve,
                                limits or ReceiveLimits())
            self._receiver = _Receiver(me.robot, config)
            for peer in self.peers:
                self._links[peer.robot] = _Link(self._context, me, peer, send_hwm, self._curve_client)
        except BaseException:
            self.close()
            raise
        self._poller = zmq.Poller()
        self._monitors_due = 0.0  # when every link's monitor is next read, waited on or not
        self._poller.register(self._receiver.fileno(), zmq.POLLIN)
        for link in self._links.values():
            self._poller.register(link.monitor, zmq.POLLIN)
        self._log_start(fault)

    def _log_start(self, fault: FaultConfig | None) -> None:
        """Where it listens and whom it dials; loudly, links without authentication and injected faults."""
        me, curve = self.me, self._curve
        log.info("robot %s listening on %s; peers: %s", me.robot, me.url,
                 ", ".join(str(peer) for peer in self.peers) or "none")
        if curve is None:
            log.warning("robot %s: peer links are PLAIN (no CURVE): any process that can reach %s can send "
                        "messages in a teammate's name", me.robot, me.url)
        else:
            log.info("robot %s: CURVE on every peer link; %d team keys accepted", me.robot,
                     len(curve.team_public_keys))
        if self._faults is not None:
            log.warning("robot %s: fault injection is ON: %s", me.robot, fault)

    def _curve_client(self, dealer: zmq.Socket, peer: Endpoint) -> None:
        """Make a DEALER a CURVE client that only talks to ``peer``'s listed key."""
        if self._curve is None:
            return
        dealer.setsockopt(zmq.CURVE_SERVERKEY, self._curve.team_public_keys[peer.robot])
        dealer.setsockopt(zmq.CURVE_PUBLICKEY, self._curve.public_key)
        dealer.setsockopt(zmq.CURVE_SECRETKEY, self._curve.secret_key)

    # -- sending ------------------------------------------------------------------------------------

    def send(self, msg: dict[str, Any], to: str | None = None) -> None:
        """Send ``msg`` to robot ``to``, or to every peer when ``to`` is None. Never blocks.

        Fills in ``v``, ``robot``, ``seq`` and ``time`` when missing (the caller's dict is not changed).
        Raises :class:`.wire.WireError` for a message that is not valid on the wire and ``ValueError`` for
        a ``to`` that is not a teammate, both being programming errors of the caller.
        """
        out = dict(msg)
        out.setdefault("v", WIRE_VERSION)
        if out.setdefault("robot", self.me.robot) != self.me.robot:
            raise WireError(f"robot {self.me.robot} cannot send as {out['robot']!r}")
        if "seq" not in out:
            out["seq"] = self._seq
        if type(out["seq"]) is int:
            self._seq = max(self._seq, out["seq"] + 1)
        out.setdefault("time", self._clock())
        data = encode(out)
        if to is None:
            targets: Iterable[_Link] = self._links.values()
        elif to in self._links:
            targets = (self._links[to],)
        else:
            raise ValueError(f"{to!r} is not a peer of {self.me.robot} (peers: {', '.join(self._links)})")
        self._flush_due()
        for link in targets:
            if self._faults is None:
                self._transmit(link, data, out["type"])
            else:
                self._inject(link, data, out["type"])

    def _inject(self, link: _Link, data: bytes, kind: str) -> None:
        assert self._faults is not None
        delays = self._faults.plan(link.peer.robot)
        if not delays:
            self.stats.fault_dropped += 1
        self.stats.fault_duplicated += max(0, len(delays) - 1)
        now = time.monotonic()
        for delay in delays:
            if delay <= 0:
                self._transmit(link, data, kind)
            else:
                self.stats.fault_delayed += 1
                heapq.heappush(self._delayed, (now + delay, next(self._order), link.peer.robot, data, kind))

    def _flush_due(self) -> None:
        """Send the delayed copies whose time has come (fault injection only)."""
        now = time.monotonic()
        while self._delayed and self._delayed[0][0] <= now:
            _, _, robot, data, kind = heapq.heappop(self._delayed)
            self._transmit(self._links[robot], data, kind)

    def _transmit(self, link: _Link, data: bytes, kind: str) -> None:
        try:
            link.dealer.send(data, zmq.NOBLOCK, copy=len(data) < 4096)
        except zmq.Again:
            self.stats.send_dropped += 1
            self.stats.send_dropped_by_peer[link.peer.robot] += 1
            return
        self.stats.messages_sent += 1
        self.stats.bytes_sent += len(data)
        self.stats.sent_by_type[kind] += 1

    # -- receiving ----------------------------------------------------------------------------------

    def poll(self, timeout_s: float = 0.0) -> list[dict[str, Any]]:
        """What has arrived, as decoded valid messages, oldest first per sender.

        Waits up to ``timeout_s`` for the first message when none is waiting; then takes what is there
        without waiting more. Malformed, spoofed, foreign or over-budget frames were dropped and counted
        by the receive process (:mod:`.inbox`).
        """
        deadline = time.monotonic() + max(0.0, timeout_s)
        received: list[dict[str, Any]] = []
        ready: set[Any] = set()  # what the last wait found readable
        for peer in self._moved() if self._moved is not None else ():
            self.redial(peer)
        while True:
            self._flush_due()
            self._drain_monitors(ready)
            self._read_inbox(received)
            now = time.monotonic()
            remaining = deadline - now
            if received or remaining <= 0:
                return received
            if self._delayed:  # wake up when the next delayed copy is due
                remaining = min(remaining, max(0.0, self._delayed[0][0] - now))
            if self._receiver is not None and self._receiver.proc is None:  # restarting: try again soon
                remaining = min(remaining, INBOX_RETRY_S)
            ready = {sock for sock, _ in self._poller.poll(max(1, math.ceil(remaining * 1000)))}

    def _read_inbox(self, received: list[dict[str, Any]]) -> None:
        receiver = self._receiver
        assert receiver is not None
        fd = receiver.fileno() if receiver.proc is not None else None
        first = len(received)
        receiver.read(received)
        for msg in received[first:]:
            self.stats.messages_received += 1
            self.stats.received_by_type[msg["type"]] += 1
        for name in COUNTERS:
            setattr(self.stats, name, receiver.count(name))
        self.stats.receiver_restarts = receiver.restarts
        if receiver.proc is not None and receiver.fileno() != fd:  # a new receive process: poll its pipe
            if fd is not None:
                self._poller.unregister(fd)
            self._poller.register(receiver.fileno(), zmq.POLLIN)
        elif receiver.proc is None and fd is not None:
            self._poller.unregister(fd)

    # -- links --------------------------------------------------------------------------------------

    def _drain_monitors(self, ready: set[Any] | None = None) -> None:
        """Handle the links' socket events: every link's, or only those of the monitors in ``ready``.

        ``poll`` passes what its wait found readable (the monitors are in its poller): asking every
        monitor on every wake-up, a read that finds nothing raising, was a fifth of the loop's CPU with
        seven teammates. Events that came while the robot was not waiting are found by the next wait, or
        by the sweep of every monitor each ``MONITOR_SWEEP_S`` (a robot whose messages never stop
        coming may not wait at all).
        """
        now = time.monotonic()
        if ready is None or now >= self._monitors_due:  # and all of them now and then, whatever the waits
            ready, self._monitors_due = None, now + MONITOR_SWEEP_S
        links = self._links.values() if ready is None else [
            link for link in self._links.values() if link.monitor in ready]
        for link in links:
            while link.monitor.getsockopt(zmq.EVENTS) & zmq.POLLIN:
                try:
                    event = recv_monitor_message(link.monitor, zmq.NOBLOCK)
                except zmq.Again:
                    break
                self._on_link_event(link, event["event"])

    def _on_link_event(self, link: _Link, event: int) -> None:
        robot = link.peer.robot
        if event == zmq.EVENT_HANDSHAKE_SUCCEEDED:
            link.up = True
            log.info("robot %s: link to %s at %s is up", self.me.robot, robot, link.peer.url)
        elif event == zmq.EVENT_DISCONNECTED:
            if link.up:
                log.info("robot %s: link to %s is down; redialling", self.me.robot, robot)
            link.up = False
        else:
            self._throttle.warning(f"handshake {robot}", f"robot {self.me.robot}: handshake with {robot} at "
                                   f"{link.peer.url} failed ({_EVENT_NAMES.get(event, event)})")

    def redial(self, peer: Endpoint) -> None:
        """Reach teammate ``peer.robot`` at ``peer`` from now on (it moved: restarted on another port).

        Its old link is closed with whatever was queued on it (the protocol tolerates loss, and a
        moved robot is a new incarnation that learns the state from the next digest).
        """
        old = self._links.get(peer.robot)
        if old is None:
            raise ValueError(f"{peer.robot!r} is not a peer of {self.me.robot} (peers: {', '.join(self._links)})")
        if old.peer == peer:
            return
        self._poller.unregister(old.monitor)
        old.close()
        link = _Link(self._context, self.me, peer, self._send_hwm, self._curve_client)
        self._links[peer.robot] = link
        self._poller.register(link.monitor, zmq.POLLIN)
        self.peers = [peer if p.robot == peer.robot else p for p in self.peers]
        log.warning("robot %s: %s moved from %s to %s; redialling", self.me.robot, peer.robot, old.peer.url, peer.url)

    def fileno(self) -> int:
        """A file descriptor that turns readable when messages arrive (for a caller's own poller or select).

        It changes when the receive process is restarted; ``poll`` itself always watches the current one.
        """
        assert self._receiver is not None
        return self._receiver.fileno() if self._receiver.proc is not None else -1

    @property
    def _router(self) -> int:  # the benchmarks' hosted-robot poller registers this; use fileno()
        return self.fileno()

    def connected_peers(self) -> set[str]:
        """The teammates our messages can reach right now (their link's handshake has completed)."""
        self._drain_monitors()
        return {robot for robot, link in self._links.items() if link.up}

    def wait_connected(self, timeout_s: float, peers: Iterable[str] | None = None) -> bool:
        """Wait until the links to ``peers`` (default: all) are up; False if the time ran out first."""
        wanted = set(self._links if peers is None else peers)
        deadline = time.monotonic() + timeout_s
        while not wanted <= self.connected_peers():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            zmq.select([link.monitor for link in self._links.values()], [], [], min(remaining, 0.05))
        return True

    # -- lifetime -----------------------------------------------------------------------------------

    def close(self) -> None:
        """Close every socket at once (linger 0: unsent messages are dropped). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        for link in self._links.values():
            link.close()
        if self._receiver is not None:
            self._receiver.close()
        self._context.term()

    def __enter__(self) -> PeerTransport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if not getattr(self, "_closed", True):
            self.close()


_EVENT_NAMES = {
    zmq.EVENT_HANDSHAKE_FAILED_AUTH: "authentication refused",
    zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL: "protocol error",
    zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL: "no detail",
}
