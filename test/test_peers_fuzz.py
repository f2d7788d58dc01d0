"""Fuzzing the wire decoder: whatever a peer sends, ``decode`` raises WireError or returns a valid message.

Any other exception would be a crash of the robot's receive path; a hang would stop its update loop.
Each example runs under a deadline, so a slow path shows up as a failure, not as a long test.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from multi_robot_task_tree.peers.wire import SCHEMA, WIRE_VERSION, WireError, decode, encode, validate

pytestmark = pytest.mark.slow  # thousands of hypothesis examples

FUZZ = settings(max_examples=600, deadline=200, suppress_health_check=[HealthCheck.too_slow])
# Structured inputs cost more to generate; fewer of them still reach every field check.
FUZZ_STRUCTURED = settings(FUZZ, max_examples=250)

json_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=80)
)
json_values = st.recursive(
    json_scalars,
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=12), inner, max_size=6),
    max_leaves=40,
)
field_names = st.sampled_from(
    sorted({"v", "type", "robot", "seq", "time"} | {name for fields in SCHEMA.values() for name in fields})
)


@st.composite
def near_valid_messages(draw) -> dict:
    """A message that gets past the first checks often, so the field checks are exercised too."""
    msg = {
        "v": draw(st.sampled_from([WIRE_VERSION, WIRE_VERSION, 0, WIRE_VERSION + 1, str(WIRE_VERSION), float(WIRE_VERSION)])),
        "type": draw(st.sampled_from([*SCHEMA, "nope", ""])),
        "robot": draw(st.sampled_from(["pr2", "baxter", "", "x" * 40, "a b"]) | st.text(max_size=40)),
        "seq": draw(st.integers(min_value=-3, max_value=2**60) | json_scalars),
        "time": draw(st.floats() | json_scalars),
    }
    for name in draw(st.lists(field_names, max_size=8)):
        msg[name] = draw(json_values)
    return msg


def check_outcome(data: bytes) -> None:
    try:
        out = decode(data)
    except WireError as err:
        assert str(err), "a rejection must say why"
        return
    # Accepted: it must be a clean, re-encodable message of a known type.
    assert out["type"] in SCHEMA and out["v"] == WIRE_VERSION
    assert decode(encode(out)) == out


@FUZZ
@given(st.binary(max_size=2000))
@example(b"\x00")
@example(b'{"v":3,"type":"claim"' + b"," * 3000)
@example(b"[" * 60000)
@example(b"-" + b"9" * 70000)
def test_arbitrary_bytes(data):
    check_outcome(data)


@FUZZ
@given(json_values)
def test_arbitrary_json(value):
    check_outcome(json.dumps(value).encode("utf-8", "surrogatepass"))


@FUZZ_STRUCTURED
@given(near_valid_messages())
def test_near_valid_messages(msg):
    check_outcome(json.dumps(msg).encode("utf-8", "surrogatepass"))


@FUZZ_STRUCTURED
@given(near_valid_messages())
def test_validate_and_encode_raise_only_wire_errors(msg):
    for action in (validate, encode):
        try:
            action(msg)
        except WireError:
            pass


@st.composite
def valid_messages(draw) -> dict:
    kind = draw(st.sampled_from(sorted(SCHEMA)))
    node = st.from_regex(r"[A-Za-z0-9_.-]{1,64}", fullmatch=True)
    robot = st.from_regex(r"[A-Za-z0-9_-]{1,32}", fullmatch=True)
    finite = st.floats(allow_nan=False, allow_infinity=False)
    count = st.integers(min_value=0, max_value=2**53)
    status = st.fixed_dictionaries({"node": node, "activation_level": finite, "activation_potential": finite,
                                    "active": st.booleans(), "done": st.booleans(), "peer_active": st.booleans(),
                                    "peer_done": st.booleans(), "owner": st.just("") | robot})
    digest = st.from_regex(r"[0-9a-f]{1,128}", fullmatch=True)
    fields = {
        "hello": {"tree": digest, "incarnation": count},
        "heartbeat": {"tree": digest, "incarnation": count, "busy": st.booleans(), "complete": st.booleans(),
                      "formed": st.booleans()},
        "claim": {"node": node, "claim": count, "potential": finite},
        "reserve": {"node": node, "claim": count, "potential": finite, "after": st.lists(node, max_size=3),
                    "at": finite},
        "grant": {"node": node, "claim": count, "to": robot},
        "deny": {"node": node, "claim": count, "to": robot,
                 "reason": st.text(st.characters(exclude_categories=["Cs"]), max_size=200)},
        "release": {"node": node, "claim": count},
        "done": {"node": node, "claim": count},
        "digest": {"done": st.lists(st.tuples(node, robot).map(list), max_size=5),
                   "held": st.lists(st.tuples(node, count).map(list), max_size=5), "last_claim": count,
                   "tree": digest},
        "states": {"nodes": st.lists(status, max_size=5)},
    }[kind]
    body = draw(st.fixed_dictionaries(fields))
    return {"v": WIRE_VERSION, "type": kind, "robot": draw(robot), "seq": draw(count), "time": draw(finite), **body}


@FUZZ
@given(valid_messages())
def test_every_valid_message_round_trips(msg):
    out = decode(encode(msg))
    assert out == {k: (float(v) if isinstance(v, float) else v) for k, v in msg.items()}
    assert all(math.isfinite(out[k]) for k in ("time",))
