"""The receive side of a robot's links, in a process of its own: a ROUTER that reads, checks and passes on.

Why a process: libzmq 4.3.5 (the one pyzmq bundles, and the last release) can be made to abort the
process that reads a socket. A connection whose receive queue is full has its input stopped; if the
peer then resets it, the engine marks itself failed (``_io_error``) without tearing down, and the next
thing it writes asserts ``!_io_error`` in ``out_event``. The robots' own sockets write nothing of their
own (no ZMTP heartbeats), but a sender with a team key that puts a PING behind the messages that fill
the queue makes the engine answer it when the queue drains: ``Assertion failed: !_io_error
(src/stream_engine_base.cpp:310)``, SIGABRT. No socket option closes that, so the reading happens
here: if this process dies, the robot's :class:`~.transport.PeerTransport` counts it, logs it and
starts another on the same port within a fraction of a second, and the robot itself goes on.

Here: the ZAP handler (team keys only), the bounded reading (:class:`ReceiveLimits`), the wire checks
and the sender checks. Out, to the robot on stdout, one JSON line per batch: ``{"m": [messages],
"s": {counters}}``, and ``{"log": text}`` for the warnings (rate-limited here). In, on stdin: one line
of configuration (the endpoint, the keys, the limits); its end (the robot closed the pipe, or died)
ends this process.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import struct
import sys
import threading
import time
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any

import zmq

from .curve import ZAP_DOMAIN, ZapHandler
from .wire import MAX_MESSAGE_BYTES, WireError, decode

log = logging.getLogger("multi_robot_task_tree.peers")

RECV_HWM = 32
"""Messages ZeroMQ queues per inbound connection before it stops reading that connection's socket (the
sender's queue fills next): with :data:`MAX_FRAME_BYTES`, at most about 2 MiB per connection."""
MAX_FRAME_BYTES = MAX_MESSAGE_BYTES + 1024
"""A frame bigger than any valid message (plus CURVE's framing) makes ZeroMQ drop the sender's connection
before it is buffered."""
TCP_KEEPALIVE_IDLE_S = 1
TCP_KEEPALIVE_INTVL_S = 1
TCP_KEEPALIVE_CNT = 3
TCP_MAXRT_MS = 3000
"""A link to a machine that vanished (no TCP reset) is torn down by the kernel and redialled: after
about 4 s idle (keepalive probes) or 3 s of unacknowledged data. Not ZeroMQ's own heartbeats: a
heartbeat is a write, and see the module docstring."""
LOG_INTERVAL_S = 1.0

COUNTERS = ("bytes_received", "malformed", "spoofed", "unknown_sender", "over_budget", "bad_connection",
            "auth_refused")
"""What this process counts and reports to the robot (fields of ``TransportStats``)."""

_UNKNOWN_SENDER = "<unknown>"
_REFUSAL_EVENTS = (
    zmq.EVENT_HANDSHAKE_FAILED_AUTH | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
)
_MAX_EVENTS = 1000  # monitor events read per round at most
_MAX_TRACKED = 4096  # sender budgets and bad connections remembered at most
_MAX_BATCH = 500  # messages passed on per line at most


def tcp_options(sock: zmq.Socket, ipv6: bool) -> None:
    """What every socket of the robots sets: no linger, dead links found by TCP (not by ZMTP heartbeats)."""
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.TCP_KEEPALIVE, 1)
    sock.setsockopt(zmq.TCP_KEEPALIVE_IDLE, TCP_KEEPALIVE_IDLE_S)
    sock.setsockopt(zmq.TCP_KEEPALIVE_INTVL, TCP_KEEPALIVE_INTVL_S)
    sock.setsockopt(zmq.TCP_KEEPALIVE_CNT, TCP_KEEPALIVE_CNT)
    sock.setsockopt(zmq.TCP_MAXRT, TCP_MAXRT_MS)
    if ipv6:
        sock.setsockopt(zmq.IPV6, 1)


@dataclass(frozen=True)
class ReceiveLimits:
    """How much work the receive side does at most, whoever sends what.

    Reading a frame and dropping it unread is cheap (a few microseconds); decoding one is not, and what
    it costs depends on what is in it, not on its size alone (60 KB of JSON that checks out until the
    last of 4,000 list entries takes 10-30 ms to refuse, 60 KB of zeros 0.06 ms). So: a global rate of
    frames and bytes read (each frame read counts, decoded or dropped: with CURVE every byte read was
    decrypted, and unread bytes stay encrypted in the kernel's buffers), and per sender key (per connection without
    CURVE) a rate of messages decoded and a share of the time spent decoding, measured. Beyond either a
    frame is dropped unread and counted in ``over_budget``; when the reads run out, the rest waits in
    ZeroMQ's queues (bounded by :data:`RECV_HWM` per connection; the senders' queues fill next). Each
    rate comes with a burst of about as much again, far above what a robot sends (a few messages per
    cycle, decoded in tens of microseconds each) and far below what costs the robot its period.
    """

    frames_per_s: float = 10_000.0  # frames read, all connections together
    frame_burst: float = 2_000.0
    bytes_per_s: float = 32 * 2**20  # bytes read, all connections together: what ZeroMQ decrypts for us
    byte_burst: float = 8 * 2**20
    messages_per_s: float = 500.0  # decoded, per sender key
    message_burst: float = 2_000.0
    decode_share: float = 0.05  # seconds spent decoding per second, per sender key
    decode_burst_s: float = 0.1

    @classmethod
    def unlimited(cls) -> ReceiveLimits:
        """No limits: for measuring the sockets alone (loopback_bench)."""
        inf = math.inf
        return cls(inf, inf, inf, inf, inf, inf, inf, inf)


class LogThrottle:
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


class _Bucket:
    """A token bucket: ``rate`` tokens per second, at most ``burst`` saved up; ``charge`` may go into debt."""

    __slots__ = ("rate", "burst", "tokens", "at")

    def __init__(self, rate: float, burst: float, now: float):
        self.rate, self.burst, self.tokens, self.at = rate, burst, burst, now

    def _refill(self, now: float) -> None:
        self.tokens = min(self.burst, self.tokens + (now - self.at) * self.rate)
        self.at = now

    def take(self, amount: float, now: float) -> bool:
        """Take ``amount`` if it is there."""
        if self.rate == math.inf:
            return True
        self._refill(now)
        if self.tokens < amount:
            return False
        self.tokens -= amount
        return True

    def solvent(self, now: float) -> bool:
        """Not in debt (for costs known only afterwards, charged with :meth:`charge`)."""
        if self.rate == math.inf:
            return True
        self._refill(now)
        return self.tokens > 0

    def charge(self, amount: float) -> None:
        if self.rate != math.inf:
            self.tokens -= amount

    def wait_s(self, amount: float) -> float:
        """Seconds until ``amount`` tokens are there (as of the last refill)."""
        return max(0.0, (amount - self.tokens) / self.rate) if self.rate != math.inf else 0.0


class _Output:
    """Lines to the robot, from the reading loop and the ZAP handler's thread."""

    def __init__(self, fd: int):
        self._fd = fd
        self._lock = threading.Lock()

    def send(self, doc: dict[str, Any]) -> None:
        data = (json.dumps(doc, separators=(",", ":"), ensure_ascii=False) + "\n").encode("utf-8")
        with self._lock:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view):]


class _Forward(logging.Handler):
    """This process's warnings go to the robot, which logs them as its own."""

    def __init__(self, out: _Output):
        super().__init__(logging.INFO)
        self._out = out

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self._out.send({"log": record.getMessage(), "level": record.levelno})
        except OSError:
            pass  # the robot is gone; this process ends on its next read of stdin


class Inbox:
    """The ROUTER, its ZAP handler and monitor, and the checks between a frame and a message."""

    def __init__(self, config: dict[str, Any], out: _Output):
        self.robot: str = config["robot"]
        self.team: set[str] = set(config["team"])
        self.curve = config.get("curve")  # {"secret": z85, "keys": {robot: z85}} or None
        self.limits = ReceiveLimits(**config.get("limits", {}))
        self.out = out
        self.counts: Counter[str] = Counter()
        self._throttle = LogThrottle(log)
        self._reads = _Bucket(self.limits.frames_per_s, self.limits.frame_burst, time.monotonic())
        self._read_bytes = _Bucket(self.limits.bytes_per_s, self.limits.byte_burst, time.monotonic())
        self._budgets: dict[object, tuple[_Bucket, _Bucket]] = {}  # sender key -> (messages, decode time)
        self._bad_connections: dict[bytes, float] = {}  # routing id -> when it sent an invalid message
        self.context = zmq.Context()
        self.zap = None
        if self.curve is not None:  # the handler is up before the ROUTER binds, so no handshake goes unchecked
            robot_of_key = {key.encode(): robot for robot, key in self.curve["keys"].items()}
            self.zap = ZapHandler(self.context, robot_of_key, self.robot)
        self.router = self.context.socket(zmq.ROUTER)
        if self.curve is not None:
            self.router.setsockopt(zmq.CURVE_SERVER, 1)
            self.router.setsockopt(zmq.CURVE_SECRETKEY, self.curve["secret"].encode())
            self.router.setsockopt(zmq.ZAP_DOMAIN, ZAP_DOMAIN)
            self.router.setsockopt(zmq.ZAP_ENFORCE_DOMAIN, 1)  # no handler, no entry
        # No ROUTER_HANDOVER: a connection presenting a routing id in use is ignored by ZeroMQ, never given
        # the other's place (the robots' DEALERs present none and get fresh ids).
        tcp_options(self.router, ipv6=config["ipv6"])
        self.router.setsockopt(zmq.RCVHWM, RECV_HWM)
        self.router.setsockopt(zmq.MAXMSGSIZE, MAX_FRAME_BYTES)
        self.monitor = self.router.get_monitor_socket(_REFUSAL_EVENTS)
        self.router.bind(config["url"])

    def close(self) -> None:
        self.router.disable_monitor()
        self.monitor.close(linger=0)
        self.router.close(linger=0)
        if self.zap is not None:
            self.zap.close()
        self.context.term()

    def run(self, stdin: int) -> None:
        """Read, check and pass on until the robot closes our stdin."""
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        poller.register(self.monitor, zmq.POLLIN)
        poller.register(stdin, zmq.POLLIN)
        resting = zmq.Poller()  # out of budget: wait for the budget, not for the (readable) ROUTER
        resting.register(stdin, zmq.POLLIN)
        wait_ms: int | None = None
        while True:
            events = dict((resting if wait_ms is not None else poller).poll(wait_ms))
            if stdin in events and not os.read(stdin, 4096):
                return
            before = sum(self.counts.values())
            self._drain_refusals()
            batch: list[dict[str, Any]] = []
            starved = not self._drain_router(batch)
            doc: dict[str, Any] = {}
            if batch:
                doc["m"] = batch
            if sum(self.counts.values()) != before:
                doc["s"] = dict(self.counts)
            if doc:
                self.out.send(doc)
            # Out of reads: leave the rest queued in ZeroMQ and come back when the budget allows, in steps of
            # at least 10 ms (a flood is then read in chunks, not in a wake-up per frame).
            wait_ms = max(10, math.ceil(1000 * max(self._reads.wait_s(1.0), self._read_bytes.wait_s(1.0)))) \
                if starved else None

    def _drain_router(self, batch: list[dict[str, Any]]) -> bool:
        """Read what is queued until the read budget runs out (False) or nothing is left (True)."""
        router = self.router
        while len(batch) < _MAX_BATCH:
            now = time.monotonic()
            if not (self._read_bytes.solvent(now) and self._reads.take(1.0, now)):
                return False
            try:
                routing_id = router.recv(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                return True
            if not routing_id.more:  # a ROUTER always gives the routing id and then the frames
                continue
            frame = router.recv(copy=False)
            size = len(frame)
            extra = 0
            while frame.more:  # a message is one frame: read the rest away, one frame at a time
                frame = router.recv(copy=False)
                size += len(frame)
                extra += 1
            self.counts["bytes_received"] += size
            self._read_bytes.charge(float(size))
            self._accept(routing_id.bytes, frame, extra, now, batch)
        return True

    def _accept(self, connection: bytes, frame: zmq.Frame, extra: int, now: float,
                batch: list[dict[str, Any]]) -> None:
        if connection in self._bad_connections:
            self.counts["bad_connection"] += 1
            return
        # Whose key sent it (CURVE: our ZAP handler's verdict; without CURVE nobody's: each connection is
        # only itself).
        key_robot = frame.get("User-Id") if self.curve is not None else None
        messages, decode_time = self._budget(key_robot if key_robot is not None else connection, now)
        if not (decode_time.solvent(now) and messages.take(1.0, now)):
            self.counts["over_budget"] += 1
            shown = f"{key_robot}'s key" if key_robot else "a plain connection"
            self._throttle.warning(f"budget {key_robot or _UNKNOWN_SENDER}",
                                   f"robot {self.robot}: dropped unread a message from {shown}: over its "
                                   f"budget of {self.limits.messages_per_s:g} messages and "
                                   f"{self.limits.decode_share:.0%} of the time decoding")
            return
        if extra:
            self._reject("malformed", connection, key_robot, f"{extra + 1} frames instead of 1")
            return
        started = time.perf_counter()
        try:
            msg = decode(frame.bytes)
        except WireError as err:
            decode_time.charge(time.perf_counter() - started)
            self._reject("malformed", connection, key_robot, str(err))
            return
        decode_time.charge(time.perf_counter() - started)
        robot = msg["robot"]
        if self.curve is not None and robot != key_robot:
            self._reject("spoofed", connection, key_robot, f"message says it is from {robot!r}")
            return
        if robot not in self.team:
            self._reject("unknown_sender", connection, key_robot, f"{robot!r} is not a teammate")
            return
        batch.append(msg)

    def _budget(self, key: object, now: float) -> tuple[_Bucket, _Bucket]:
        """The sender's (messages, decoding time) buckets."""
        budget = self._budgets.get(key)
        if budget is None:
            if len(self._budgets) >= _MAX_TRACKED:  # plain mode, many connections: start afresh
                self._budgets.clear()
            budget = (_Bucket(self.limits.messages_per_s, self.limits.message_burst, now),
                      _Bucket(self.limits.decode_share, self.limits.decode_burst_s, now))
            self._budgets[key] = budget
        return budget

    def _reject(self, counter: str, connection: bytes, key_robot: str | None, reason: str) -> None:
        """Drop an invalid message, and everything its connection sends from now on.

        The robots encode with the same checks as ``decode``, so a connection that sends one invalid
        message is not one of theirs working normally: the rest of what it sends is dropped unread.
        """
        self.counts[counter] += 1
        if len(self._bad_connections) >= _MAX_TRACKED:
            self._bad_connections.pop(next(iter(self._bad_connections)))
        self._bad_connections[connection] = time.monotonic()
        # Log per key; plain connections share one line, so strangers cannot multiply the log lines.
        key = key_robot or _UNKNOWN_SENDER
        shown = f"a connection with {key_robot}'s key" if key_robot else "a plain connection"
        what = counter.replace("_", " ")
        self._throttle.warning(key, f"robot {self.robot}: dropped {what} message from {shown}: {reason}; "
                               "its connection is ignored from now on")

    def _drain_refusals(self) -> None:
        """Count and log the connections the ROUTER refused at the handshake (wrong key, not CURVE)."""
        for _ in range(_MAX_EVENTS):
            try:  # a monitor event: (uint16 event, uint32 value) and the endpoint
                head, _endpoint = self.monitor.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                return
            self.counts["auth_refused"] += 1
            kind, value = struct.unpack("=HI", head)  # not zmq.utils.monitor: it imports asyncio (slow start)
            if kind == zmq.EVENT_HANDSHAKE_FAILED_AUTH:
                continue  # the ZAP handler logged why (which key, from where)
            if kind == zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL and value == zmq.PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH:
                why = ("it is not CURVE (a plain ZeroMQ client)" if self.curve is not None
                       else "it uses CURVE, and these links are plain")
            elif kind == zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL:  # the connection broke during the handshake
                why = (f"its handshake did not complete ({'not CURVE, or ' if self.curve else ''}it gave up; "
                       f"errno {value})")
            else:
                why = f"its handshake failed (protocol error {value:#x})"
            self._throttle.warning("refused", f"robot {self.robot}: refused a connection: {why} "
                                   f"({self.counts['auth_refused']} refused so far)")


def config_for(robot: str, url: str, ipv6: bool, team: list[str], curve: Any, limits: ReceiveLimits) -> dict:
    """The configuration line for :func:`main` (``curve``: a :class:`.curve.CurveConfig` or None)."""
    config: dict[str, Any] = {"robot": robot, "url": url, "ipv6": ipv6, "team": sorted(team),
                              "limits": asdict(limits)}
    if curve is not None:
        config["curve"] = {"secret": curve.secret_key.decode("ascii"),
                           "keys": {name: key.decode("ascii") for name, key in curve.team_public_keys.items()}}
    return config


def main() -> int:
    # The robot decides when this process ends (it closes our stdin, or dies): signals meant for the
    # robot's terminal or launcher are not ours to act on.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stdin, out = sys.stdin.fileno(), _Output(sys.stdout.fileno())
    line = b""
    while not line.endswith(b"\n"):
        chunk = os.read(stdin, 65536)
        if not chunk:
            return 1
        line += chunk
    config = json.loads(line)
    log.addHandler(_Forward(out))
    log.setLevel(logging.INFO)
    log.propagate = False
    try:
        try:
            inbox = Inbox(config, out)
        except zmq.ZMQError as err:
            # errno too: the robot tells a port another process holds (EADDRINUSE) from other failures
            out.send({"error": f"cannot listen on {config['url']}: {err}", "errno": err.errno})
            return 2
        out.send({"ready": True})
        inbox.run(stdin)
    except OSError:  # the robot is gone (its end of our stdout is closed)
        pass
    # Nothing is left to flush (linger 0 everywhere): leave at once, the kernel closes the sockets.
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
