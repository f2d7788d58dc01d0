"""ZeroMQ links between the robots of a team.

Shape: every robot binds ONE ``ROUTER`` socket (its receive side) on the endpoint the configuration gives
it, and connects one ``DEALER`` per teammate to that teammate's ``ROUTER`` (its send side).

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
* ``poll`` reads what has arrived, decodes it with :mod:`.wire`, and returns only valid messages from
  teammates. Everything else is dropped and counted in :attr:`PeerTransport.stats`; a burst of bad
  input costs at most one log line per second per sender. The work is bounded (:class:`ReceiveLimits`):
  frames read per second, messages and bytes decoded per second per key, and a connection that sent
  one invalid frame is never decoded again. A flood from one connection therefore costs the loop a
  bounded share of its time and the process a bounded amount of memory, and cannot crowd out another
  connection's messages (ZeroMQ reads the connections in turn).
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
import random
import re
import socket
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import zmq
from zmq.utils.monitor import recv_monitor_message

from ..errors import InputError
from .curve import ZAP_DOMAIN, CurveConfig, ZapHandler
from .faults import FaultConfig, FaultInjector
from .wire import MAX_MESSAGE_BYTES, ROBOT_NAME, WIRE_VERSION, WireError, decode, encode

log = logging.getLogger("multi_robot_task_tree.peers")

SEND_HWM = 1000
"""Messages queued per peer before ``send`` drops (about a second of the busiest traffic we make)."""
RECV_HWM = 32
"""Messages ZeroMQ queues per inbound connection before it stops reading that connection's socket (the
sender's queue fills next): with :data:`MAX_FRAME_BYTES`, at most about 2 MiB per connection."""
RECONNECT_IVL_MS = 50
RECONNECT_IVL_MAX_MS = 500
"""A peer that starts late or restarts is connected to within about half a second."""
TCP_KEEPALIVE_IDLE_S = 1
TCP_KEEPALIVE_INTVL_S = 1
TCP_KEEPALIVE_CNT = 3
TCP_MAXRT_MS = 3000
"""A link to a machine that vanished (no TCP reset) is torn down by the kernel and redialled: after
about 4 s idle (keepalive probes) or 3 s of unacknowledged data. Not ZeroMQ's own heartbeats: in
libzmq 4.3.5 a heartbeat written on a connection that was reset while its receive queue was full
aborts the process (``Assertion failed: !_io_error``), and a peer can bring about both halves."""
MAX_FRAME_BYTES = MAX_MESSAGE_BYTES + 1024
"""A frame bigger than any valid message (plus CURVE's framing) makes ZeroMQ drop the sender's connection
before it is buffered."""
LOG_INTERVAL_S = 1.0

_UNKNOWN_SENDER = "<unknown>"
_HOST_CHARS = re.compile(r"[A-Za-z0-9_.:-]+")


class TransportError(RuntimeError):
    """The transport cannot run: e.g. its endpoint cannot be bound."""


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


@dataclass(frozen=True)
class ReceiveLimits:
    """How much work the receive side does at most, whoever sends what.

    Reading a frame and dropping it unread is cheap (a few microseconds); decoding one is not (a 60 KB
    frame of JSON is half a millisecond). So: a global rate of frames read (each frame read counts,
    read or dropped), and per sender key (per connection without CURVE) a rate of messages and bytes
    decoded. Frames beyond a rate are dropped unread and counted in ``over_budget``; when the reads run
    out, ``poll`` waits and leaves the rest in ZeroMQ's queues (bounded by :data:`RECV_HWM` per
    connection, the senders' queues fill next). Rates are per second with a burst of as much again, far
    above what a robot sends (a few messages per cycle) and far below what costs the loop its period.
    """

    frames_per_s: float = 50_000.0  # frames read, all connections together
    frame_burst: float = 10_000.0
    messages_per_s: float = 2_000.0  # decoded, per sender key
    message_burst: float = 4_000.0
    bytes_per_s: float = 4 * 1024 * 1024  # decoded, per sender key
    byte_burst: float = 4 * 1024 * 1024

    @classmethod
    def unlimited(cls) -> ReceiveLimits:
        """No limits: for measuring the sockets alone (loopback_bench)."""
        inf = math.inf
        return cls(inf, inf, inf, inf, inf, inf)


class _Bucket:
    """A token bucket: ``rate`` tokens per second, at most ``burst`` saved up."""

    __slots__ = ("rate", "burst", "tokens", "at")

    def __init__(self, rate: float, burst: float, now: float):
        self.rate, self.burst, self.tokens, self.at = rate, burst, burst, now

    def take(self, amount: float, now: float) -> bool:
        if self.rate == math.inf:
            return True
        self.tokens = min(self.burst, self.tokens + (now - self.at) * self.rate)
        self.at = now
        if self.tokens < amount:
            return False
        self.tokens -= amount
        return True

    def wait_s(self, amount: float) -> float:
        """Seconds until ``amount`` tokens are there (as of the last ``take``)."""
        return max(0.0, (amount - self.tokens) / self.rate) if self.rate != math.inf else 0.0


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

    @property
    def rejected(self) -> int:
        """Everything that arrived and was not handed to the controller."""
        return self.malformed + self.spoofed + self.unknown_sender + self.over_budget + self.bad_connection


class _LogThrottle:
    """At most one log line per interval per key; the lines say how many were held back."""

    def __init__(self, logger: logging.Logger, interval_s: float = LOG_INTERVAL_S):
        self._log = logger
        self._interval_s = interval_s
        self._last: dict[str, float] = {}
        self._held: Counter[str] = Counter()

    def warning(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < self._interval_s:
            self._held[key] += 1
            return
        held = self._held.pop(key, 0)
        self._last[key] = now
        more = f" (and {held} more like it in the last {self._interval_s:g} s)" if held else ""
        self._log.warning("%s%s", text, more)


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


_REFUSAL_EVENTS = (
    zmq.EVENT_HANDSHAKE_FAILED_AUTH | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
)
_MAX_EVENTS = 1000  # monitor events read per poll at most
_MAX_TRACKED = 4096  # sender budgets and bad connections remembered at most

_LINK_EVENTS = (
    zmq.EVENT_HANDSHAKE_SUCCEEDED
    | zmq.EVENT_DISCONNECTED
    | zmq.EVENT_HANDSHAKE_FAILED_AUTH
    | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
    | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
)


def _tcp_options(sock: zmq.Socket, ipv6: bool) -> None:
    """What every socket of ours sets: no linger, dead links found by TCP (not by ZMTP heartbeats)."""
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.TCP_KEEPALIVE, 1)
    sock.setsockopt(zmq.TCP_KEEPALIVE_IDLE, TCP_KEEPALIVE_IDLE_S)
    sock.setsockopt(zmq.TCP_KEEPALIVE_INTVL, TCP_KEEPALIVE_INTVL_S)
    sock.setsockopt(zmq.TCP_KEEPALIVE_CNT, TCP_KEEPALIVE_CNT)
    sock.setsockopt(zmq.TCP_MAXRT, TCP_MAXRT_MS)
    if ipv6:
        sock.setsockopt(zmq.IPV6, 1)


class _Link:
    """Our send side towards one teammate: a DEALER, its monitor, and whether the link is up."""

    def __init__(self, context: zmq.Context, me: Endpoint, peer: Endpoint, send_hwm: int,
                 setup: Callable[[zmq.Socket, Endpoint], None] | None):
        self.peer = peer
        self.up = False
        # No routing id: the receiver does not go by names (see the module docstring).
        self.dealer = context.socket(zmq.DEALER)
        _tcp_options(self.dealer, ipv6=":" in peer.host)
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


class PeerTransport:
    """One robot's links to its teammates: ``send`` to them, ``poll`` what they sent.

    ``me`` is bound (its host is an IP address or a host name), every endpoint in ``peers`` is connected
    to. ``curve`` (a :class:`.curve.CurveConfig`) authenticates every link; ``fault`` (a
    :class:`.faults.FaultConfig`) injects loss, delay, duplication and partitions on the send side.
    ``clock`` stamps the ``time`` field of messages that do not carry one; ``limits`` bounds the work
    of the receive side (:class:`ReceiveLimits`). Like a ZeroMQ socket, a transport belongs to one
    thread: call it from the controller's loop only.
    """

    def __init__(self, me: Endpoint, peers: list[Endpoint], *, curve: CurveConfig | None = None,
                 fault: FaultConfig | None = None, clock: Callable[[], float] = time.time,
                 send_hwm: int = SEND_HWM, limits: ReceiveLimits | None = None):
        self.me = me
        self.peers = list(peers)
        self.stats = TransportStats()
        self._links: dict[str, _Link] = {}
        self._closed = True  # until the sockets exist
        self._clock = clock
        self._seq = 0
        self._throttle = _LogThrottle(log)
        self._faults = FaultInjector(fault, me.robot) if fault is not None and fault.enabled else None
        self._delayed: list[tuple[float, int, str, bytes, str]] = []  # (due, order, peer, data, type)
        self._order = itertools.count()
        self._team = {peer.robot for peer in self.peers}
        if me.robot in self._team:
            raise InputError(None, "peers", f"robot {me.robot!r} is listed as its own peer")
        if len(self._team) != len(self.peers):
            names = [peer.robot for peer in self.peers]
            twice = sorted({name for name in names if names.count(name) > 1})
            raise InputError(None, "peers", f"robot {', '.join(twice)} listed more than once")
        self._curve = curve
        if curve is not None:
            unknown = sorted(self._team - set(curve.team_public_keys))
            if unknown:
                raise InputError(None, "team", f"no public key for robot {', '.join(unknown)}")
            self._robot_of_key = curve.robot_of_key()
        self._zap: ZapHandler | None = None
        self._limits = limits or ReceiveLimits()
        self._reads = _Bucket(self._limits.frames_per_s, self._limits.frame_burst, time.monotonic())
        self._budgets: dict[object, tuple[_Bucket, _Bucket]] = {}  # sender key -> (messages, bytes)
        self._bad_connections: dict[bytes, float] = {}  # routing id -> when it sent an invalid frame

        self._context = zmq.Context()
        self._router = self._context.socket(zmq.ROUTER)
        self._closed = False
        try:
            if curve is not None:  # the handler is up before the ROUTER binds, so no handshake goes unchecked
                self._zap = ZapHandler(self._context, self._robot_of_key, me.robot)
            if curve is not None:
                self._router.setsockopt(zmq.CURVE_SERVER, 1)
                self._router.setsockopt(zmq.CURVE_SECRETKEY, curve.secret_key)
                self._router.setsockopt(zmq.ZAP_DOMAIN, ZAP_DOMAIN)
                self._router.setsockopt(zmq.ZAP_ENFORCE_DOMAIN, 1)  # no handler, no entry
            # No ROUTER_HANDOVER: a connection presenting a routing id in use is ignored by ZeroMQ, never
            # given the other's place (our own DEALERs present none and get fresh ids).
            _tcp_options(self._router, ipv6=":" in me.host)
            self._router.setsockopt(zmq.RCVHWM, RECV_HWM)
            self._router.setsockopt(zmq.MAXMSGSIZE, MAX_FRAME_BYTES)
            self._router_monitor = self._router.get_monitor_socket(_REFUSAL_EVENTS)
            try:
                self._router.bind(me.url)
            except zmq.ZMQError as err:
                raise TransportError(f"robot {me.robot} cannot listen on {me.url}: {err}") from None
            for peer in self.peers:
                self._links[peer.robot] = _Link(self._context, me, peer, send_hwm, self._curve_client)
        except BaseException:
            self.close()
            raise
        self._poller = zmq.Poller()
        self._poller.register(self._router, zmq.POLLIN)
        self._poller.register(self._router_monitor, zmq.POLLIN)
        for link in self._links.values():
            self._poller.register(link.monitor, zmq.POLLIN)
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
        without waiting more. Malformed, spoofed, foreign or over-budget frames are dropped and counted.
        """
        deadline = time.monotonic() + max(0.0, timeout_s)
        received: list[dict[str, Any]] = []
        while True:
            self._flush_due()
            self._drain_monitors()
            self._drain_refusals()
            starved = not self._drain_router(received)
            now = time.monotonic()
            remaining = deadline - now
            if received or remaining <= 0:
                return received
            if starved:  # out of reads: leave the rest queued in ZeroMQ and wait for the budget
                time.sleep(min(remaining, max(0.001, self._reads.wait_s(1.0))))
                continue
            if self._delayed:  # wake up when the next delayed copy is due
                remaining = min(remaining, max(0.0, self._delayed[0][0] - now))
            self._poller.poll(max(1, math.ceil(remaining * 1000)))

    def _drain_router(self, received: list[dict[str, Any]]) -> bool:
        """Read what is queued until the read budget runs out; False if it ran out first."""
        router = self._router
        while True:
            now = time.monotonic()
            if not self._reads.take(1.0, now):
                return False
            try:
                routing_id = router.recv(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                return True
            if not routing_id.more:  # a ROUTER always gives the routing id and then the frames
                continue
            frame = router.recv(copy=False)
            self.stats.bytes_received += len(frame)
            extra = 0
            while frame.more:  # a message is one frame: read the rest away, one frame at a time
                frame = router.recv(copy=False)
                self.stats.bytes_received += len(frame)
                extra += 1
            self._accept(routing_id.bytes, frame, extra, now, received)

    def _accept(self, connection: bytes, frame: zmq.Frame, extra: int, now: float,
                received: list[dict[str, Any]]) -> None:
        if connection in self._bad_connections:
            self.stats.bad_connection += 1
            return
        # Whose key sent it (CURVE: our ZAP handler's verdict; without CURVE nobody's: each connection
        # is only itself).
        key_robot = frame.get("User-Id") if self._curve is not None else None
        budget_key = key_robot if key_robot is not None else connection
        shown = key_robot or "a plain connection"
        if not self._within_budget(budget_key, len(frame), now):
            self.stats.over_budget += 1
            self._throttle.warning(f"budget {budget_key!r}", f"robot {self.me.robot}: dropped unread a "
                                   f"message from {shown}: over its budget of {self._limits.messages_per_s:g} "
                                   f"messages and {self._limits.bytes_per_s / 1e6:g} MB per second")
            return
        if extra:
            self._reject("malformed", connection, key_robot, f"{extra + 1} frames instead of 1")
            return
        try:
            msg = decode(frame.bytes)
        except WireError as err:
            self._reject("malformed", connection, key_robot, str(err))
            return
        robot = msg["robot"]
        if self._curve is not None and robot != key_robot:
            self._reject("spoofed", connection, key_robot, f"message says it is from {robot!r}")
            return
        if robot not in self._team:
            self._reject("unknown_sender", connection, key_robot, f"{robot!r} is not a teammate")
            return
        self.stats.messages_received += 1
        self.stats.received_by_type[msg["type"]] += 1
        received.append(msg)

    def _within_budget(self, key: object, size: int, now: float) -> bool:
        budget = self._budgets.get(key)
        if budget is None:
            if len(self._budgets) >= _MAX_TRACKED:  # plain mode, many connections: start afresh
                self._budgets.clear()
            limits = self._limits
            budget = (_Bucket(limits.messages_per_s, limits.message_burst, now),
                      _Bucket(limits.bytes_per_s, limits.byte_burst, now))
            self._budgets[key] = budget
        messages, size_budget = budget
        return messages.take(1.0, now) and size_budget.take(float(size), now)

    def _reject(self, counter: str, connection: bytes, key_robot: str | None, reason: str) -> None:
        """Drop an invalid message, and everything its connection sends from now on.

        Our robots encode with the same checks as ``decode``, so a connection that sends one invalid
        message is not one of ours working normally: the rest of what it sends is dropped unread.
        """
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        if len(self._bad_connections) >= _MAX_TRACKED:
            self._bad_connections.pop(next(iter(self._bad_connections)))
        self._bad_connections[connection] = time.monotonic()
        # Log per key; plain connections share one line, so strangers cannot multiply the log lines.
        key = key_robot or _UNKNOWN_SENDER
        shown = f"a connection with {key_robot}'s key" if key_robot else "a plain connection"
        what = counter.replace("_", " ")
        self._throttle.warning(key, f"robot {self.me.robot}: dropped {what} message from {shown}: {reason}; "
                               "its connection is ignored from now on")

    def _drain_refusals(self) -> None:
        """Count and log the connections our ROUTER refused at the handshake (wrong key, not CURVE)."""
        for _ in range(_MAX_EVENTS):
            try:
                event = recv_monitor_message(self._router_monitor, zmq.NOBLOCK)
            except zmq.Again:
                return
            self.stats.auth_refused += 1
            kind, value = event["event"], event["value"]
            if kind == zmq.EVENT_HANDSHAKE_FAILED_AUTH:
                continue  # the ZAP handler logged why (which key, from where)
            if kind == zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL and value == zmq.PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH:
                why = ("it is not CURVE (a plain ZeroMQ client)" if self._curve is not None
                       else "it uses CURVE, and these links are plain")
            elif kind == zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL:  # the connection broke during the handshake
                why = (f"its handshake did not complete ({'not CURVE, or ' if self._curve else ''}it gave up; "
                       f"errno {value})")
            else:
                why = f"handshake failed ({_EVENT_NAMES.get(kind, kind)}, code {value:#x})"
            self._throttle.warning("refused", f"robot {self.me.robot}: refused a connection: {why} "
                                   f"({self.stats.auth_refused} refused so far)")

    # -- links --------------------------------------------------------------------------------------

    def _drain_monitors(self) -> None:
        for link in self._links.values():
            while True:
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
        if hasattr(self, "_router_monitor"):
            self._router.disable_monitor()
            self._router_monitor.close(linger=0)
        self._router.close(linger=0)
        if self._zap is not None:
            self._zap.close()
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
