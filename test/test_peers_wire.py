"""The wire format: every type round-trips, and every kind of malformed input is refused with a reason."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from multi_robot_task_tree.peers import wire
from multi_robot_task_tree.peers.wire import SCHEMA, WIRE_VERSION, WireError, decode, encode
from multi_robot_task_tree.tree.nodes import STATE_FIELDS, NodeState, state_fields

DIGEST = "ab" * 32
STATUS = {"node": "0.1", "activation_level": 0.5, "activation_potential": 2.0, "active": True, "done": False,
          "peer_active": True, "peer_done": False, "owner": "pr2"}

# One valid example of every message type (the test below fails when a type is added without one).
EXAMPLES: dict[str, dict] = {
    "hello": {"tree": DIGEST, "incarnation": 3},
    "heartbeat": {"tree": DIGEST, "incarnation": 3, "busy": False, "complete": False, "formed": True},
    "claim": {"node": "0.1.0", "claim": 17, "potential": 1.25},
    "reserve": {"node": "0.1.1", "claim": 18, "potential": 1.25, "after": ["0.1.0"], "at": 41.5},
    "grant": {"node": "0.1.0", "claim": 17, "to": "baxter"},
    "deny": {"node": "0.1.0", "claim": 17, "to": "baxter", "reason": "pr2 holds it (potential 2.0 > 1.25)"},
    "release": {"node": "0.1.0", "claim": 17},
    "done": {"node": "0.1.0", "claim": 17},
    "digest": {"done": [["0.0", "pr2"], ["0.1.0", "baxter"]], "held": [["0.1.1", 18]], "last_claim": 18,
               "tree": DIGEST},
    "states": {"nodes": [dict(STATUS), {**STATUS, "node": "0.2", "owner": "", "active": False}]},
}


def message(kind: str, **changes) -> dict:
    msg = {"v": WIRE_VERSION, "type": kind, "robot": "pr2", "seq": 5, "time": 1712.25, **EXAMPLES[kind]}
    msg.update(changes)
    return msg


def raw(obj) -> bytes:
    return json.dumps(obj).encode()


def refused(data: bytes) -> str:
    with pytest.raises(WireError) as err:
        decode(data)
    return str(err.value)


def test_every_type_has_an_example():
    assert set(EXAMPLES) == set(SCHEMA)


def built(kind: str) -> dict:
    """EXAMPLES[kind] made by its builder, from the values the example holds."""
    fields = dict(EXAMPLES[kind])
    if kind == "digest":
        fields["done"] = dict(fields["done"])
        fields["held"] = [tuple(pair) for pair in fields["held"]]
    if kind == "heartbeat":
        return wire.heartbeat(fields.pop("tree"), fields.pop("incarnation"), **fields)
    return wire.BUILDERS[kind](**fields)


def test_every_type_has_one_builder_and_its_messages_are_the_schemas():
    assert list(wire.BUILDERS) == list(SCHEMA)
    for kind in SCHEMA:
        msg = built(kind)
        assert msg == {"type": kind, **EXAMPLES[kind]}, kind
        assert decode(encode({"v": WIRE_VERSION, "robot": "pr2", "seq": 1, "time": 0.0, **msg}))["type"] == kind


def test_a_digest_lists_what_is_done_in_leaf_order():
    msg = wire.digest(DIGEST, {"0.2": "pr2", "0.1": "baxter"}, [], 0)
    assert msg["done"] == [["0.1", "baxter"], ["0.2", "pr2"]]


@pytest.mark.parametrize("kind", sorted(SCHEMA))
def test_round_trip(kind):
    msg = message(kind)
    data = encode(msg)
    assert decode(data) == msg
    assert b" " not in data.replace(b"pr2 holds it (potential 2.0 > 1.25)", b"")  # compact


def test_ints_in_float_fields_come_back_as_floats():
    out = decode(raw(message("claim", potential=0, time=3)))
    assert type(out["potential"]) is float and type(out["time"]) is float
    out = decode(raw(message("states", nodes=[{**STATUS, "activation_level": 1}])))
    assert type(out["nodes"][0]["activation_level"]) is float


def test_common_fields_come_first():
    assert list(decode(raw(message("claim"))))[:5] == ["v", "type", "robot", "seq", "time"]


def test_a_node_status_is_its_node_state_under_its_own_names():
    assert tuple(wire.NODE_STATUS) == ("node", *STATE_FIELDS)
    state = NodeState(0.25, 3.0, active=True, peer_done=True, owner="baxter")
    assert wire.node_status("0.1", state) == {"node": "0.1", **state_fields(state)}
    msg = wire.states([wire.node_status("0.1", state), wire.node_status("0.2", NodeState())])
    (back, empty) = decode(encode({"v": WIRE_VERSION, "robot": "pr2", "seq": 1, "time": 0.0, **msg}))["nodes"]
    assert NodeState.from_fields(SimpleNamespace(**back)) == state and empty["owner"] == ""


def test_node_status_is_small():
    # The published implementation pickled 216 bytes per node's state; one more node must cost less.
    status = {**STATUS, "node": "0.1.2", "activation_level": 0.123456789, "activation_potential": 1 / 3}
    one, two = (len(encode(message("states", nodes=[status] * n))) for n in (1, 2))
    assert two - one < 216


@pytest.mark.parametrize(
    "data, reason",
    [
        (b"\xff\xfe{}", "not UTF-8"),
        (b"{not json", "not JSON"),
        (b"", "not JSON"),
        (b"[1, 2]", "must be a JSON object"),
        (b'"hello"', "must be a JSON object"),
        (b"{}", "missing field v"),
        (raw({"v": WIRE_VERSION - 1, "type": "hello"}), f"unsupported wire version {WIRE_VERSION - 1}"),
        (raw({"v": str(WIRE_VERSION), "type": "hello"}), "unsupported wire version"),
        (raw({"v": True, "type": "hello"}), "unsupported wire version"),
        (raw({"v": WIRE_VERSION}), "missing field type"),
        (raw({"v": WIRE_VERSION, "type": "steal"}), "unknown message type 'steal'"),
        (raw({"v": WIRE_VERSION, "type": 7}), "unknown message type 7"),
        (b'{"v":2,"v":2,"type":"hello"}', "duplicate key 'v'"),
        (b"[" * 70000, "over the 65536-byte limit"),
        (b"[" * 60000, "nested too deeply"),
        (b"1" * 5000, "not JSON"),
    ],
)
def test_malformed_bytes(data, reason):
    assert reason in refused(data)


@pytest.mark.parametrize(
    "kind, changes, reason",
    [
        ("claim", {"seq": -1}, "claim.seq: expected an int in 0..2**53"),
        ("claim", {"seq": 1.5}, "claim.seq: expected a non-negative int, got float"),
        ("claim", {"seq": True}, "claim.seq: expected a non-negative int, got bool"),
        ("claim", {"seq": 2**60}, "claim.seq"),
        ("claim", {"time": "now"}, "claim.time: expected a number"),
        ("states", {"nodes": [{**STATUS, "activation_level": None}]}, "states.nodes[0].activation_level: expected a number"),
        ("states", {"nodes": [{**STATUS, "active": 1}]}, "states.nodes[0].active: expected true or false"),
        ("states", {"nodes": [{**STATUS, "node": "x" * 65}]}, "states.nodes[0].node: expected a node id of 1-64"),
        ("states", {"nodes": [{**STATUS, "node": ""}]}, "states.nodes[0].node"),
        ("states", {"nodes": [{**STATUS, "node": "0.1 ; rm -rf"}]}, "states.nodes[0].node"),
        ("states", {"nodes": [{**STATUS, "owner": "nobody!"}]}, "states.nodes[0].owner: expected a robot name"),
        ("claim", {"robot": "r" * 33}, "claim.robot: expected a robot name of 1-32"),
        ("claim", {"robot": "pr 2"}, "claim.robot"),
        ("claim", {"robot": ""}, "claim.robot"),
        ("hello", {"tree": "XYZ"}, "hello.tree: expected a lower-case hex digest"),
        ("hello", {"incarnation": -3}, "hello.incarnation"),
        ("claim", {"extra": 1}, "claim: unknown field 'extra'"),
        ("deny", {"reason": "x" * 201}, "deny.reason: longer than 200 characters"),
        ("deny", {"to": 5}, "deny.to: expected a robot name"),
        ("digest", {"done": "0.1"}, "digest.done: expected a list of [node, robot] pairs"),
        ("digest", {"done": ["0.1"]}, "digest.done[0]: expected a [node id, robot] pair"),
        ("digest", {"done": [["0.1", "pr2"], ["0.2", 3]]}, "digest.done[1][1]: expected a robot name"),
        ("digest", {"last_claim": -1}, "digest.last_claim"),
        ("digest", {"held": [["0.1"]]}, "digest.held[0]: expected a [node id, claim id] pair"),
        ("digest", {"held": [["0.1", -1]]}, "digest.held[0][1]"),
        ("states", {"nodes": [{**STATUS, "activation_level": "high"}]}, "states.nodes[0].activation_level: expected a number"),
        ("states", {"nodes": [{"node": "0.1"}]}, "states.nodes[0]: missing fields activation_level, activation_potential, active, done, peer_active"),
        ("states", {"nodes": [5]}, "states.nodes[0]: expected a node status object"),
    ],
)
def test_wrong_fields(kind, changes, reason):
    text = refused(raw(message(kind, **changes)))
    assert reason in text, text
    with pytest.raises(WireError):  # encode refuses what decode would refuse
        encode(message(kind, **changes))


@pytest.mark.parametrize("kind", sorted(SCHEMA))
def test_missing_each_field(kind):
    for field in ["robot", "seq", "time", *EXAMPLES[kind]]:
        msg = message(kind)
        del msg[field]
        assert f"missing field {field}" in refused(raw(msg))


@pytest.mark.parametrize("constant", [b"NaN", b"Infinity", b"-Infinity"])
def test_non_finite_numbers(constant):
    data = raw(message("states")).replace(b'"activation_level": 0.5', b'"activation_level": ' + constant)
    assert b"activation_level" in data and constant in data
    assert "not a valid number" in refused(data)
    with pytest.raises(WireError, match="finite"):
        encode(message("states", nodes=[{**STATUS, "activation_level": float(constant.decode().replace("Infinity", "inf"))}]))


def test_overflowing_float_is_refused():
    data = raw(message("states")).replace(b'"activation_level": 0.5', b'"activation_level": 1e999')
    assert "finite" in refused(data)


def test_oversize_encode_is_refused():
    many = [{**STATUS, "node": f"0.{i}"} for i in range(1000)]
    with pytest.raises(WireError, match="over the 65536-byte limit"):
        encode(message("states", nodes=many))


def test_lone_surrogate_in_text():
    assert "UTF-8" in refused(b'{"v":%d,"type":"deny","robot":"pr2","seq":1,"time":0,"node":"0","claim":1,'
                              b'"to":"baxter","reason":"\\ud800"}' % WIRE_VERSION)


def test_non_ascii_reason_is_fine():
    msg = message("deny", reason="Greifer blockiert – 12 °C")
    assert decode(encode(msg)) == msg


def test_decode_accepts_bytearray_and_refuses_str():
    assert decode(bytearray(encode(message("hello"))))["type"] == "hello"
    with pytest.raises(WireError, match="expected bytes"):
        decode("{}")  # type: ignore[arg-type]


def test_error_messages_stay_short_for_huge_values():
    text = refused(raw(message("claim", node="x" * 5000)))
    assert len(text) < 200


def test_wire_error_is_a_value_error():
    assert issubclass(wire.WireError, ValueError)
