"""Events, the journal, and executions derived from events."""

import pytest

from multi_robot_task_tree.analysis.executions import (
    ArmMotion,
    arm_motions,
    executions_from_events,
    run_start_of,
)
from multi_robot_task_tree.apps.journal import Journal
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.robot.events import Event, EventKind

K = EventKind
CUP, TEA, MEAT = "PickAndPlace(Cup)", "PickAndPlace(Tea)", "PickAndPlace(Meat)"


def ev(t, robot, kind, label="", claim=0, **kw):
    node = {"": "", CUP: "0.0", TEA: "0.1", MEAT: "0.2"}[label]
    return Event(t, robot, kind, node=node, label=label, claim=claim, **kw)


def test_event_round_trips_and_leaves_out_empty_fields():
    event = ev(1.5, "pr2", K.DENY, CUP, claim=7, peer="baxter", reason="outbid")
    data = event.to_dict()
    assert data == {"time": 1.5, "robot": "pr2", "kind": "deny", "node": "0.0", "label": CUP,
                    "peer": "baxter", "claim": 7, "reason": "outbid"}
    assert Event.from_dict(data) == event
    assert Event(0.0, "pr2", K.BEGIN).to_dict() == {"time": 0.0, "robot": "pr2", "kind": "begin"}


@pytest.mark.parametrize("data, where", [
    ([], "event: expected a mapping"),
    ({"robot": "pr2", "kind": "begin"}, "event.time: missing"),
    ({"time": "soon", "robot": "pr2", "kind": "begin"}, "event.time: expected a finite number"),
    ({"time": float("nan"), "robot": "pr2", "kind": "begin"}, "event.time"),
    ({"time": 1, "robot": "", "kind": "begin"}, "event.robot"),
    ({"time": 1, "robot": "pr2", "kind": "teleport"}, "event.kind: 'teleport' is not one of"),
    ({"time": 1, "robot": "pr2", "kind": "claim", "claim": -1}, "event.claim"),
    ({"time": 1, "robot": "pr2", "kind": "claim", "claim": True}, "event.claim"),
    ({"time": 1, "robot": "pr2", "kind": "deny", "peer": 3}, "event.peer: expected a string"),
    ({"time": 1, "robot": "pr2", "kind": "begin", "colour": "red"}, "event.colour: unknown field"),
])
def test_bad_event_data_is_a_located_input_error(data, where):
    with pytest.raises(InputError) as err:
        Event.from_dict(data, file="j.jsonl")
    assert str(err.value).startswith("j.jsonl: ") and where in str(err.value)


def test_executions_pair_start_with_the_end_of_the_same_claim():
    events = [
        ev(0.5, "pr2", K.BEGIN), ev(0.4, "baxter", K.BEGIN),
        ev(1.0, "pr2", K.START, CUP, claim=11), ev(1.2, "baxter", K.START, TEA, claim=21),
        ev(3.0, "baxter", K.FAILED, TEA, claim=21, reason="dropped"),
        ev(4.0, "pr2", K.DONE, CUP, claim=11),
        ev(4.5, "baxter", K.START, TEA, claim=22),
    ]
    runs = executions_from_events(events)
    assert run_start_of(events) == 0.4
    got = [(e.robot, e.behavior, round(e.start, 3), e.end and round(e.end, 3), e.outcome) for e in runs]
    assert got == [("pr2", CUP, 0.6, 3.6, "done"), ("baxter", TEA, 0.8, 2.6, "failed"),
                   ("baxter", TEA, 4.1, None, "running")]
    assert [e.success for e in runs] == [True, False, False]


def test_a_start_without_an_end_is_interrupted_once_its_robot_stopped_or_restarted():
    events = [
        ev(0.0, "pr2", K.BEGIN), ev(1.0, "pr2", K.START, CUP, claim=11),
        ev(2.0, "pr2", K.END, reason="killed"),
        ev(2.5, "baxter", K.PEER_GONE, peer="pr2"),  # presumed gone is no proof: see the next case
        ev(3.0, "pr2", K.BEGIN), ev(3.5, "pr2", K.START, TEA, claim=31),
        ev(5.0, "pr2", K.BEGIN),
        ev(0.0, "baxter", K.BEGIN), ev(1.0, "baxter", K.START, TEA, claim=1), ev(9.0, "baxter", K.PEER_GONE, peer="pr2"),
    ]
    runs = {(e.robot, e.start): e for e in executions_from_events(events, run_start=0.0)}
    assert (runs[("pr2", 1.0)].outcome, runs[("pr2", 1.0)].end) == ("interrupted", 2.0)
    assert (runs[("pr2", 3.5)].outcome, runs[("pr2", 3.5)].end) == ("interrupted", 5.0)
    assert runs[("baxter", 1.0)].outcome == "running" and runs[("baxter", 1.0)].end is None


def test_the_journal_reads_back_what_it_wrote_and_tolerates_a_cut_last_line(tmp_path):
    path = str(tmp_path / "pr2.journal")
    journal = Journal(path)
    written = [ev(0.0, "pr2", K.BEGIN), ev(1.0, "pr2", K.START, CUP, claim=5), ev(2.0, "pr2", K.DONE, CUP, claim=5)]
    for event in written:
        journal.write(event)
    journal.file.write('{"time": 3.0, "robot": "pr2", "ki')  # the process died mid-line
    journal.close()
    assert Journal.read(path) == written
    assert Journal.done_labels(path, "pr2") == {CUP}
    assert Journal.done_labels(path, "baxter") == set()
    assert Journal.read(str(tmp_path / "none")) == []


def test_a_bad_line_inside_the_journal_is_named(tmp_path):
    path = tmp_path / "pr2.journal"
    path.write_text('{"time": 0, "robot": "pr2", "kind": "begin"}\nnot json\n{"time": 1, "robot": "pr2", "kind": "end"}\n')
    with pytest.raises(InputError, match="line 2: not JSON"):
        Journal.read(str(path))
    path.write_text('{"time": 0, "robot": "pr2", "kind": "fly"}\n')
    with pytest.raises(InputError, match=r"pr2.journal: line 1.kind"):
        Journal.read(str(path))


def test_an_event_from_a_message_of_either_reader():
    class Stamp:  # a bag reader's time
        sec, nanosec = 12, 500_000_000

    class Header:
        stamp = Stamp()

    class Msg:
        header = Header()
        robot, kind, node, label, peer, claim, reason = "pr2", "grant", "0.1", "PickAndPlace(Tea)", "baxter", 9, ""

    event = Event.from_message(Msg())
    assert event == Event(12.5, "pr2", K.GRANT, node="0.1", label=TEA, peer="baxter", claim=9)
    Msg.kind = "hover"
    with pytest.raises(InputError, match="TaskEvent.kind"):
        Event.from_message(Msg())
    with pytest.raises(InputError, match="not a TaskEvent message"):
        Event.from_message(object())


def test_a_step_cut_short_that_the_world_later_shows_done_is_done_by_its_robot():
    events = [
        ev(0.0, "pr2", K.BEGIN), ev(0.0, "baxter", K.BEGIN),
        ev(1.0, "pr2", K.START, CUP, claim=11), ev(1.5, "pr2", K.END, reason="node gone"),
        ev(6.0, "baxter", K.WORLD_DONE, CUP, reason="Cup is already at its place"),
        ev(7.0, "baxter", K.START, TEA, claim=21), ev(8.0, "baxter", K.END, reason="killed"),
    ]
    runs = {e.behavior: e for e in executions_from_events(events)}
    assert (runs[CUP].robot, runs[CUP].outcome, runs[CUP].end) == ("pr2", "done", 6.0)
    assert runs[TEA].outcome == "interrupted"  # nobody found the Tea done


def test_a_step_finished_in_the_world_ends_no_later_than_its_robots_next_start():
    """A restarted robot whose killed process began the Meat, which its arm finished, takes the Tea; the
    Meat is found done in the world only later: it ended before the Tea began (one motion at a time)."""
    events = [
        ev(0.0, "pr2", K.BEGIN), ev(0.0, "baxter", K.BEGIN),
        ev(1.0, "baxter", K.START, MEAT, claim=11), ev(1.5, "baxter", K.END, reason="killed"),
        ev(4.0, "baxter", K.BEGIN),
        ev(5.0, "baxter", K.START, TEA, claim=21), ev(9.0, "baxter", K.DONE, TEA, claim=21),
        ev(12.0, "pr2", K.WORLD_DONE, MEAT, reason="Meat is already at its place"),
    ]
    runs = {e.behavior: e for e in executions_from_events(events)}
    assert (runs[MEAT].outcome, runs[MEAT].end) == ("done", 5.0)
    assert runs[TEA].start >= runs[MEAT].end



def test_arm_motions_run_from_the_first_sample_showing_them_to_the_first_that_does_not():
    samples = [(1.0, {"Cup": "pr2"}), (2.0, {"Cup": "pr2", "Tea": "baxter"}), (4.0, {"Tea": "baxter"}),
               (5.0, {"Tea": "baxter", "Cup": "baxter"})]
    assert arm_motions(samples) == [
        ArmMotion("pr2", "Cup", 1.0, 4.0), ArmMotion("baxter", "Tea", 2.0, None),
        ArmMotion("baxter", "Cup", 5.0, None)]


def test_a_leaf_done_in_the_world_with_no_start_on_record_is_the_world_s_motion():
    """A robot killed just after its arm began took its START with it; the world saw its arm do it."""
    events = [
        ev(0.0, "pr2", K.BEGIN), ev(0.0, "baxter", K.BEGIN),
        ev(1.0, "baxter", K.START, TEA, claim=21), ev(5.0, "baxter", K.DONE, TEA, claim=21),
        ev(6.0, "baxter", K.WORLD_DONE, CUP, reason="Cup is already at its place"),
        ev(6.5, "pr2", K.WORLD_DONE, CUP, reason="Cup is already at its place"),
    ]
    motions = [ArmMotion("baxter", "Tea", 1.0, 5.0), ArmMotion("pr2", "Cup", 0.5, 6.2),
               ArmMotion("pr2", "Cup", 9.0, None)]  # one begun after it was seen done: not this one
    runs = executions_from_events(events, motions=motions)
    (cup,) = [e for e in runs if e.behavior == CUP]
    assert (cup.robot, cup.outcome, cup.start, cup.end) == ("pr2", "done", 0.5, 6.2)
    assert len(runs) == 2
    assert executions_from_events(events) == [e for e in runs if e.behavior == TEA]  # no world record: no row
    # a START on record decides, whatever the world's record
    with_start = [*events, ev(0.6, "pr2", K.START, CUP, claim=11), ev(0.7, "pr2", K.END, reason="node gone")]
    (cup,) = [e for e in executions_from_events(with_start, motions=motions) if e.behavior == CUP]
    assert (cup.robot, cup.start, cup.end) == ("pr2", 0.6, 6.0)
