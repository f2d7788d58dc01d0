"""The peer wire format: versioned, schema-checked JSON.

Why JSON and a schema, not pickle: anything that can reach a robot's port can put bytes on its socket.
Unpickling those bytes would let the sender run code on the robot (the published implementation did
exactly that). Here a message is plain data, checked field by field against one table (:data:`SCHEMA`)
before the controller ever sees it, so a peer can at worst send a wrong but well-formed *statement*,
which the claim protocol and, with CURVE, authentication deal with.

The table is the single place where message types are defined: adding a type is one line in
:data:`SCHEMA`, its builder beside it (one typed function per type, gathered in :data:`BUILDERS`, so a
sender never writes a message as a dict literal), a bump of :data:`WIRE_VERSION` and a row in
``docs/wire.md``; the robot's controller then refuses to start until a handler takes the new type.

``decode`` raises :class:`WireError` and nothing else, whatever the input (the fuzz test checks that);
``encode`` runs the same checks, so a robot cannot send what its peers would refuse.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from ..tree.nodes import NodeState

WIRE_VERSION = 4
MAX_MESSAGE_BYTES = 64 * 1024
MAX_NODE_ID_CHARS = 64
MAX_ROBOT_CHARS = 32
MAX_REASON_CHARS = 200
MAX_TREE_DIGEST_CHARS = 128
# Ints are bounded so that any JSON reader (doubles, int64) reads them exactly.
MAX_INT = 2**53

ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]{1,32}")
NODE_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")
TREE_DIGEST = re.compile(r"[0-9a-f]{1,128}")


class WireError(ValueError):
    """A message that is not valid on the wire; ``str(err)`` says which field and why.

    Checks raise it with the reason alone; each level of the message adds its name on the way out
    (:meth:`at`), so a valid message, the common case, never pays for building field paths.
    """

    def __init__(self, reason: str, path: str = ""):
        self.reason, self.path = reason, path
        super().__init__(f"{path}: {reason}" if path else reason)

    def at(self, segment: str) -> WireError:
        """The same error, located one level further out (``segment`` is a field name or ``[i]``)."""
        joiner = "" if not self.path or self.path.startswith("[") else "."
        return WireError(self.reason, f"{segment}{joiner}{self.path}")


Check = Callable[[Any], Any]
"""A field check: takes the raw value, returns the clean value or raises :class:`WireError`."""


def _show(value: Any) -> str:
    """A short, safe rendering of a bad value for an error message (peer data may be huge or odd)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _type_name(value: Any) -> str:
    return {bool: "bool", int: "int", float: "float", str: "string", list: "list", dict: "object"}.get(
        type(value), type(value).__name__
    )


def count(value: Any) -> int:
    """A non-negative integer (sequence numbers, claim ids, incarnations)."""
    if type(value) is not int:
        raise WireError(f"expected a non-negative int, got {_type_name(value)} {_show(value)}")
    if not 0 <= value <= MAX_INT:
        raise WireError(f"expected an int in 0..2**53, got {_show(value)}")
    return value


def number(value: Any) -> float:
    """A finite number; ints are accepted and returned as floats (JSON does not keep the difference)."""
    kind = type(value)
    if kind is float:
        if math.isfinite(value):
            return value
        raise WireError(f"expected a finite number, got {_show(value)}")
    if kind is not int:
        raise WireError(f"expected a number, got {_type_name(value)} {_show(value)}")
    try:
        as_float = float(value)
    except OverflowError:
        raise WireError("number out of range") from None
    if not math.isfinite(as_float):
        raise WireError(f"expected a finite number, got {_show(value)}")
    return as_float


def flag(value: Any) -> bool:
    if type(value) is not bool:
        raise WireError(f"expected true or false, got {_type_name(value)} {_show(value)}")
    return value


def _pattern(regex: re.Pattern[str], what: str) -> Check:
    fullmatch = regex.fullmatch

    def check(value: Any) -> str:
        if type(value) is not str:
            raise WireError(f"expected {what}, got {_type_name(value)} {_show(value)}")
        if not fullmatch(value):
            raise WireError(f"expected {what}, got {_show(value)}")
        return value

    check.__doc__ = what
    return check


robot_name = _pattern(ROBOT_NAME, "a robot name of 1-32 characters [A-Za-z0-9_-]")
node_id = _pattern(NODE_ID, "a node id of 1-64 characters [A-Za-z0-9_.-]")
tree_digest = _pattern(TREE_DIGEST, "a lower-case hex digest of 1-128 characters")


def owner(value: Any) -> str:
    """The robot holding a node, or "" for nobody."""
    if value == "" and type(value) is str:
        return value
    return robot_name(value)


def reason(value: Any) -> str:
    """Free text for people (a deny's reason): bounded, and encodable as UTF-8."""
    if type(value) is not str:
        raise WireError(f"expected a string, got {_type_name(value)} {_show(value)}")
    if len(value) > MAX_REASON_CHARS:
        raise WireError(f"longer than {MAX_REASON_CHARS} characters ({len(value)})")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise WireError("not encodable as UTF-8 (lone surrogate)") from None
    return value


def list_of(item: Check, what: str) -> Check:
    def check(value: Any) -> list[Any]:
        if type(value) is not list:
            raise WireError(f"expected a list of {what}, got {_type_name(value)} {_show(value)}")
        clean: list[Any] = []
        try:
            for element in value:
                clean.append(item(element))
        except WireError as err:
            raise err.at(f"[{len(clean)}]") from None  # the element that failed is the next one
        return clean

    return check


def _pair(first: Check, second: Check, what: str) -> Check:
    def check(value: Any) -> list[Any]:
        if type(value) is not list or len(value) != 2:
            raise WireError(f"expected a {what} pair, got {_show(value)}")
        try:
            a = first(value[0])
        except WireError as err:
            raise err.at("[0]") from None
        try:
            b = second(value[1])
        except WireError as err:
            raise err.at("[1]") from None
        return [a, b]

    check.__doc__ = f"A ``{what}`` pair."
    return check


held_claim = _pair(node_id, count, "[node id, claim id]")  # in a digest: a claim the sender holds
done_step = _pair(node_id, robot_name, "[node id, robot]")  # in a digest: a finished leaf and who did it


def record(fields: Mapping[str, Check], what: str) -> Check:
    """An object with exactly these fields (no missing, no extra)."""

    def check(value: Any) -> dict[str, Any]:
        if type(value) is not dict:
            raise WireError(f"expected {what} object, got {_type_name(value)} {_show(value)}")
        return _fields(value, fields)

    return check


# One node's status: its id and its NodeState, field for field under NodeState's own names (tree/nodes.py
# STATE_FIELDS; the NodeState message and the analysis use the same), so no one renames them on the way.
NODE_STATUS: dict[str, Check] = {
    "node": node_id,
    "activation_level": number,
    "activation_potential": number,
    "active": flag,
    "done": flag,
    "peer_active": flag,
    "peer_done": flag,
    "owner": owner,
}

# Fields every message carries, checked before the type's own fields.
COMMON: dict[str, Check] = {
    "v": count,  # checked against WIRE_VERSION separately, for a clearer message
    "type": lambda value: value,  # checked against SCHEMA separately
    "robot": robot_name,  # the sender
    "seq": count,  # per sender, increases with every message it sends
    "time": number,  # the sender's clock, seconds
}

# The message types and their own fields: the single definition of the wire format.
SCHEMA: dict[str, dict[str, Check]] = {
    "hello": {"tree": tree_digest, "incarnation": count},
    "heartbeat": {"tree": tree_digest, "incarnation": count, "busy": flag, "complete": flag, "formed": flag},
    "claim": {"node": node_id, "claim": count, "potential": number},
    # A claim on the step the sender will take once the leaves ``after`` are done (a reservation),
    # chosen for team time ``at`` (when it expects those to end).
    "reserve": {"node": node_id, "claim": count, "potential": number,
                "after": list_of(node_id, "node ids"), "at": number},
    "grant": {"node": node_id, "claim": count, "to": robot_name},
    "deny": {"node": node_id, "claim": count, "to": robot_name, "reason": reason},
    "release": {"node": node_id, "claim": count},
    "done": {"node": node_id, "claim": count},
    # last_claim: the newest claim id the sender had issued, so a late digest cannot end a newer hold.
    "digest": {"done": list_of(done_step, "[node, robot] pairs"),
               "held": list_of(held_claim, "[node, claim] pairs"), "last_claim": count, "tree": tree_digest},
    "states": {"nodes": list_of(record(NODE_STATUS, "a node status"), "node status objects")},
}

MESSAGE_TYPES = tuple(SCHEMA)


# --- the builders: one per type, the only way a robot writes a message ---------------------------------
Message = dict[str, Any]
"""A message as a sender hands it to the transport, which adds the common fields (``v``, ``robot``,
``seq``, ``time``) and checks it against :data:`SCHEMA` on the way out."""


def hello(tree: str, incarnation: int) -> Message:
    """A robot process has started: teammates answer with their digest."""
    return {"type": "hello", "tree": tree, "incarnation": incarnation}


def heartbeat(tree: str, incarnation: int, *, busy: bool, complete: bool, formed: bool) -> Message:
    """Periodic liveness, with what a teammate needs to know to begin and to leave together."""
    return {"type": "heartbeat", "tree": tree, "incarnation": incarnation, "busy": busy, "complete": complete,
            "formed": formed}


def claim(node: str, claim: int, potential: float) -> Message:
    """The sender asks every teammate for a leaf (docs/claims.md, rule 1)."""
    return {"type": "claim", "node": node, "claim": claim, "potential": potential}


def reserve(node: str, claim: int, potential: float, after: Sequence[str], at: float) -> Message:
    """A claim on the step the sender takes once the leaves ``after`` are done, chosen for team time ``at``."""
    return {"type": "reserve", "node": node, "claim": claim, "potential": potential, "after": list(after),
            "at": at}


def grant(node: str, claim: int, to: str) -> Message:
    return {"type": "grant", "node": node, "claim": claim, "to": to}


def deny(node: str, claim: int, to: str, reason: str) -> Message:
    return {"type": "deny", "node": node, "claim": claim, "to": to, "reason": reason}


def release(node: str, claim: int) -> Message:
    """The claimant gives the leaf up (lost, timed out, failed, or refused by the world)."""
    return {"type": "release", "node": node, "claim": claim}


def done(node: str, claim: int) -> Message:
    """The sender finished the leaf (or found it done in the world) under this claim id."""
    return {"type": "done", "node": node, "claim": claim}


def digest(tree: str, done: Mapping[str, str], held: Iterable[tuple[str, int]], last_claim: int) -> Message:
    """What the sender knows is done (leaf -> who did it, sent in leaf order) and the claims it holds."""
    return {"type": "digest", "tree": tree, "done": [[node, robot] for node, robot in sorted(done.items())],
            "held": [[node, number] for node, number in held], "last_claim": last_claim}


def node_status(node: str, state: NodeState) -> Message:
    """One node's status in ``states``: its id and its :class:`~multi_robot_task_tree.tree.nodes.NodeState`,
    field for field (a test holds the names to ``STATE_FIELDS``). Written out rather than looped over
    the names: paper traffic builds one per node per cycle, and this is four times cheaper."""
    return {"node": node, "activation_level": state.activation_level,
            "activation_potential": state.activation_potential, "active": state.active, "done": state.done,
            "peer_active": state.peer_active, "peer_done": state.peer_done, "owner": state.owner}


def states(nodes: list[Message]) -> Message:
    """Node statuses (:func:`node_status`), the paper's traffic mode."""
    return {"type": "states", "nodes": nodes}


BUILDERS: dict[str, Callable[..., Message]] = {
    "hello": hello, "heartbeat": heartbeat, "claim": claim, "reserve": reserve, "grant": grant, "deny": deny,
    "release": release, "done": done, "digest": digest, "states": states,
}
"""Message type -> its builder; a test holds it to :data:`SCHEMA`, type for type."""


def check_handlers(handlers: Mapping[str, object]) -> None:
    """Every message type has a handler in ``handlers`` (type -> handler), and every handler a type.

    A receiver calls it on its dispatch table when it starts, so a type added here without a handler
    stops it at once (RuntimeError) instead of being dropped, unnoticed, whenever it arrives.
    """
    missing, extra = sorted(set(SCHEMA) - set(handlers)), sorted(set(handlers) - set(SCHEMA))
    if missing or extra:
        raise RuntimeError(f"the handlers do not match the wire format: no handler for {missing or 'none'}, "
                           f"no message type for {extra or 'none'}")

_WITH_COMMON = {kind: {**COMMON, **fields} for kind, fields in SCHEMA.items()}


def _fields(value: dict[str, Any], fields: Mapping[str, Check]) -> dict[str, Any]:
    if value.keys() != fields.keys():
        missing = [name for name in fields if name not in value]
        if missing:
            raise WireError(f"missing field{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
        extra = [name for name in value if name not in fields]
        names = ", ".join(_show(name) for name in extra[:3])
        raise WireError(f"unknown field{'s' if len(extra) > 1 else ''} {names}")
    clean, name = {}, ""
    try:
        for name, check in fields.items():
            clean[name] = check(value[name])
    except WireError as err:
        raise err.at(name) from None
    return clean


def validate(msg: Any) -> dict[str, Any]:
    """Check a message against the schema; return a clean copy (numbers as floats, common fields first).

    Raises :class:`WireError` naming the message type, the field and the reason.
    """
    if type(msg) is not dict:
        raise WireError(f"a message must be a JSON object, got {_type_name(msg)}")
    if "v" not in msg:
        raise WireError("missing field v (wire version)")
    version = msg["v"]
    if type(version) is not int or version != WIRE_VERSION:
        raise WireError(f"unsupported wire version {_show(version)} (this robot speaks {WIRE_VERSION})")
    kind = msg.get("type")
    if kind is None:
        raise WireError("missing field type")
    if type(kind) is not str or kind not in SCHEMA:
        raise WireError(f"unknown message type {_show(kind)} (known: {', '.join(MESSAGE_TYPES)})")
    try:
        return _fields(msg, _WITH_COMMON[kind])
    except WireError as err:
        raise err.at(kind) from None


def _no_constants(name: str) -> Any:
    raise WireError(f"{name} is not a valid number on the wire")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise WireError(f"duplicate key {_show(key)} in a JSON object")
        result[key] = value
    return result


def encode(msg: dict[str, Any]) -> bytes:
    """Validate a complete message and return its compact UTF-8 JSON (raises :class:`WireError`)."""
    clean = validate(msg)
    data = json.dumps(clean, separators=(",", ":"), ensure_ascii=False, allow_nan=False).encode("utf-8")
    if len(data) > MAX_MESSAGE_BYTES:
        raise WireError(f"message of {len(data)} bytes is over the {MAX_MESSAGE_BYTES}-byte limit")
    return data


def decode(data: bytes) -> dict[str, Any]:
    """Parse and check one message from a peer. Raises :class:`WireError` (only) on anything malformed."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise WireError(f"expected bytes, got {type(data).__name__}")
    if len(data) > MAX_MESSAGE_BYTES:
        raise WireError(f"message of {len(data)} bytes is over the {MAX_MESSAGE_BYTES}-byte limit")
    try:
        text = bytes(data).decode("utf-8")
    except UnicodeDecodeError as err:
        raise WireError(f"not UTF-8 (byte {err.start})") from None
    try:
        msg = json.loads(text, parse_constant=_no_constants, object_pairs_hook=_unique_keys)
    except WireError:
        raise
    except RecursionError:
        raise WireError("JSON nested too deeply") from None
    except ValueError as err:  # JSONDecodeError, and ints longer than Python's digit limit
        raise WireError(f"not JSON: {str(err)[:80]}") from None
    return validate(msg)
