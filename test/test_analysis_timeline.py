"""Checks, tables and rounds of analysis/timeline.py on hand-built execution lists."""

from __future__ import annotations

import pytest

from multi_robot_task_tree.analysis.timeline import (
    Execution,
    check_executions,
    execution_table,
    executions_from_dicts,
    makespan_of,
    paper_table,
    rounds,
    satisfied,
    summary,
    summary_table,
)
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.tree.goals import And, Or, Then
from multi_robot_task_tree.tree.nodes import Behaviour, TaskTree


def pp(obj: str) -> Behaviour:
    return Behaviour("PickAndPlace", obj)


def sandwich() -> TaskTree:
    """THEN[Left_Bread, OR[Meat, Lettuce], Right_Bread]."""
    return TaskTree("sandwich", Then([pp("Left_Bread"), Or([pp("Meat"), pp("Lettuce")]), pp("Right_Bread")]))


def tea_time() -> TaskTree:
    return TaskTree(
        "tea_time",
        And(
            [
                Then([pp("Cup"), And([pp("Sugar"), pp("Tea")])]),
                Then([pp("Left_Bread"), Or([pp("Meat"), pp("Lettuce")]), pp("Right_Bread")]),
            ]
        ),
    )


def ex(robot: str, obj: str, start: float, end: float | None, success: bool = True) -> Execution:
    return Execution(robot, f"PickAndPlace({obj})", obj, start, end,
                     ("running" if end is None else "done") if success else "failed")


def clean_tea_time() -> list[Execution]:
    return [
        ex("pr2", "Cup", 0.0, 4.0),
        ex("baxter", "Left_Bread", 0.0, 4.2),
        ex("pr2", "Sugar", 4.0, 8.0),
        ex("baxter", "Lettuce", 4.2, 8.5),
        ex("pr2", "Tea", 8.0, 12.0),
        ex("baxter", "Right_Bread", 8.5, 12.5),
    ]


def test_clean_run_has_no_violations_and_is_satisfied():
    tree = tea_time()
    runs = clean_tea_time()
    assert check_executions(tree, runs, completed=True) == []
    assert satisfied(tree, [e.behavior for e in runs])


def test_then_order_violation_names_leaves_robots_and_times():
    tree = sandwich()
    runs = [
        ex("baxter", "Left_Bread", 0.0, 4.2),
        ex("pr2", "Meat", 3.0, 7.0),  # starts before Left_Bread ended, on the other robot
        ex("baxter", "Right_Bread", 7.0, 10.0),
    ]
    violations = check_executions(tree, runs, completed=True)
    assert len(violations) == 1, violations
    msg = violations[0]
    assert "THEN order" in msg and "PickAndPlace(Meat) on pr2" in msg
    assert "3.00" in msg and "4.20" in msg and "PickAndPlace(Left_Bread)" in msg


def test_then_child_after_or_waits_for_chosen_branch():
    tree = sandwich()
    runs = [
        ex("baxter", "Left_Bread", 0.0, 4.0),
        ex("pr2", "Lettuce", 4.0, 9.0),
        ex("baxter", "Right_Bread", 8.0, 11.0),  # OR's chosen branch ended at 9.0
    ]
    violations = check_executions(tree, runs)
    assert len(violations) == 1 and "Right_Bread" in violations[0] and "9.00" in violations[0]
    runs[2] = ex("baxter", "Right_Bread", 9.0, 11.0)  # starting in the same instant is in order
    assert check_executions(tree, runs, completed=True) == []


def test_then_child_started_when_earlier_child_never_done():
    tree = sandwich()
    runs = [ex("baxter", "Left_Bread", 0.0, 4.0, success=False), ex("pr2", "Meat", 5.0, 9.0)]
    violations = check_executions(tree, runs)
    assert len(violations) == 1 and "never done" in violations[0]


def test_nested_then_inside_and():
    tree = tea_time()
    runs = clean_tea_time()
    runs[2] = ex("pr2", "Sugar", 3.5, 8.0)  # Cup ends at 4.0
    # pr2 also overlaps itself (Cup until 4.0): two violations, order and mutex.
    violations = check_executions(tree, runs, completed=True)
    assert any("THEN order" in v and "Sugar" in v for v in violations)
    assert any("robot pr2 ran two behaviours at once" in v for v in violations)
    assert len(violations) == 2


def test_leaf_done_twice_is_reported():
    tree = sandwich()
    runs = [
        ex("baxter", "Left_Bread", 0.0, 4.0),
        ex("pr2", "Left_Bread", 5.0, 9.0),
        ex("baxter", "Meat", 5.0, 8.0),
        ex("baxter", "Right_Bread", 9.0, 12.0),
    ]
    violations = check_executions(tree, runs, completed=True)
    assert len(violations) == 1
    assert "ran successfully 2 times" in violations[0] and "pr2" in violations[0] and "baxter" in violations[0]


def test_failed_attempt_then_retry_is_allowed():
    tree = sandwich()
    runs = [
        ex("pr2", "Left_Bread", 0.0, 2.0, success=False),
        ex("baxter", "Left_Bread", 2.5, 6.0),
        ex("pr2", "Meat", 6.0, 9.0),
        ex("baxter", "Right_Bread", 9.0, 12.0),
    ]
    assert check_executions(tree, runs, completed=True) == []


def test_overlapping_attempts_at_one_leaf_are_reported_even_if_one_failed():
    tree = sandwich()
    runs = [
        ex("pr2", "Left_Bread", 0.0, 3.0, success=False),
        ex("baxter", "Left_Bread", 2.0, 6.0),
        ex("pr2", "Meat", 6.0, 9.0),
        ex("baxter", "Right_Bread", 9.0, 12.0),
    ]
    violations = check_executions(tree, runs, completed=True)
    assert len(violations) == 1 and "attempted twice at once" in violations[0]


def test_or_running_two_children_is_reported():
    tree = sandwich()
    runs = [
        ex("baxter", "Left_Bread", 0.0, 4.0),
        ex("pr2", "Meat", 4.0, 8.0),
        ex("baxter", "Lettuce", 4.0, 8.0),
        ex("pr2", "Right_Bread", 8.0, 12.0),
    ]
    violations = check_executions(tree, runs, completed=True)
    assert len(violations) == 1
    assert "OR 0.1 ran 2 child subtrees" in violations[0]
    assert "Meat" in violations[0] and "Lettuce" in violations[0]


def test_or_two_children_at_once_even_if_one_fails():
    tree = sandwich()
    runs = [
        ex("baxter", "Left_Bread", 0.0, 4.0),
        ex("pr2", "Meat", 4.0, 6.0, success=False),
        ex("baxter", "Lettuce", 4.5, 8.0),
        ex("pr2", "Right_Bread", 8.0, 12.0),
    ]
    violations = check_executions(tree, runs, completed=True)
    assert len(violations) == 1 and "two children at once" in violations[0]
    # The same failure followed later by the other branch is a recovery.
    runs[2] = ex("baxter", "Lettuce", 6.0, 8.0)
    assert check_executions(tree, runs, completed=True) == []


def test_robot_running_two_behaviours_at_once():
    tree = TaskTree("and", And([pp("Left_Bread"), pp("Meat")]))
    runs = [ex("pr2", "Left_Bread", 0.0, 4.0), ex("pr2", "Meat", 3.9, 6.0)]
    violations = check_executions(tree, runs, completed=True)
    assert violations == [
        "robot pr2 ran two behaviours at once: PickAndPlace(Left_Bread) on pr2 [0.00-4.00 s] and "
        "PickAndPlace(Meat) on pr2 [3.90-6.00 s]"
    ]


def test_unfinished_execution_counts_as_running_forever():
    tree = TaskTree("and", And([pp("Left_Bread"), pp("Meat")]))
    runs = [ex("pr2", "Left_Bread", 0.0, None), ex("pr2", "Meat", 10.0, 12.0)]
    violations = check_executions(tree, runs)
    assert len(violations) == 1 and "still running" in violations[0]


def test_completed_but_unsatisfied():
    tree = tea_time()
    runs = clean_tea_time()[:-1]  # no Right_Bread
    assert check_executions(tree, runs, completed=False) == []
    violations = check_executions(tree, runs, completed=True)
    assert violations == [
        "run reported complete but the task is not satisfied: PickAndPlace(Right_Bread) never ran successfully"
    ]


def test_completed_with_or_unsatisfied_lists_the_options():
    tree = sandwich()
    runs = [ex("baxter", "Left_Bread", 0.0, 4.0)]
    violations = check_executions(tree, runs, completed=True)
    assert any("OR 0.1 has no child satisfied" in v and "Meat" in v for v in violations)


def test_unknown_behaviour_is_reported():
    tree = sandwich()
    violations = check_executions(tree, [ex("pr2", "Teapot", 0.0, 1.0)])
    assert violations and "no such behaviour" in violations[0]


def test_satisfied_rules():
    tree = sandwich()
    assert not satisfied(tree, [])
    assert not satisfied(tree, ["PickAndPlace(Left_Bread)", "PickAndPlace(Right_Bread)"])
    assert satisfied(tree, ["PickAndPlace(Left_Bread)", "PickAndPlace(Meat)", "PickAndPlace(Right_Bread)"])
    assert satisfied(tree, ["PickAndPlace(Left_Bread)", "PickAndPlace(Lettuce)", "PickAndPlace(Right_Bread)"])


def test_json_round_trip_matches_the_run_json_form():
    e = Execution("baxter", "PickAndPlace(Left_Bread)", "Left_Bread", 0.0, 4.2)
    assert e.to_dict() == {
        "robot": "baxter",
        "behavior": "PickAndPlace(Left_Bread)",
        "object": "Left_Bread",
        "start": 0.0,
        "end": 4.2,
    }
    assert Execution.from_dict(e.to_dict()) == e
    failed = ex("pr2", "Meat", 1.0, None, success=False)
    assert failed.to_dict()["outcome"] == "failed" and failed.to_dict()["end"] is None
    assert Execution.from_dict(failed.to_dict()) == failed


@pytest.mark.parametrize(
    "bad, field",
    [
        ({"behavior": "PickAndPlace(Cup)", "start": 0}, "executions[0].robot"),
        ({"robot": "pr2", "behavior": "PickAndPlace(Cup)", "start": "soon"}, "executions[0].start"),
        ({"robot": "pr2", "behavior": "PickAndPlace(Cup)", "start": 2, "end": 1}, "executions[0].end"),
        ({"robot": "", "behavior": "PickAndPlace(Cup)", "start": 0}, "executions[0].robot"),
        ("nope", "executions[0]"),
    ],
)
def test_from_dict_errors_name_the_field(bad, field):
    with pytest.raises(InputError) as info:
        executions_from_dicts([bad], file="out.json")
    assert info.value.path == field and str(info.value).startswith("out.json: " + field)


def test_execution_table_sorted_and_aligned():
    runs = [ex("pr2", "Meat", 4.0, 8.25), ex("baxter", "Left_Bread", 0.0, 4.0), ex("pr2", "Tea", 9.0, None)]
    text = execution_table(runs, title="sandwich")
    lines = text.splitlines()
    assert lines[0] == "sandwich"
    assert lines[1].split() == ["robot", "behaviour", "start", "end", "duration"]
    body = lines[3:]
    assert [line.split()[1] for line in body] == [
        "PickAndPlace(Left_Bread)",
        "PickAndPlace(Meat)",
        "PickAndPlace(Tea)",
    ]
    assert body[1].split()[2:] == ["4.00", "8.25", "4.25"]
    assert body[2].split()[2:] == ["9.00", "running", "-"]
    # Columns aligned: every row's start column ends at the same offset as the header's.
    ends = {line.index(line.split()[2]) + len(line.split()[2]) for line in body}
    assert len(ends) == 1


def test_rounds_pair_concurrent_work():
    groups = rounds(clean_tea_time())
    assert [[(e.robot, e.object) for e in g] for g in groups] == [
        [("baxter", "Left_Bread"), ("pr2", "Cup")],
        [("pr2", "Sugar"), ("baxter", "Lettuce")],
        [("pr2", "Tea"), ("baxter", "Right_Bread")],
    ]
    assert paper_table(clean_tea_time()).splitlines() == [
        "1 | baxter:Left_Bread, pr2:Cup",
        "2 | baxter:Lettuce, pr2:Sugar",
        "3 | baxter:Right_Bread, pr2:Tea",
    ]


def test_rounds_one_robot_per_round_and_sequential_work_splits():
    runs = [ex("pr2", "A", 0.0, 1.0), ex("pr2", "B", 1.0, 2.0), ex("baxter", "C", 1.5, 3.0), ex("pr2", "D", 5.0, 6.0)]
    assert [[e.object for e in g] for g in rounds(runs)] == [["A"], ["B", "C"], ["D"]]
    assert paper_table([]) == "(no behaviour ran)"


def test_summary_busy_idle():
    info = summary(clean_tea_time(), makespan=12.5, robots=["pr2", "baxter", "youbot"])
    assert info["makespan"] == 12.5
    assert info["robots"]["pr2"]["busy"] == pytest.approx(12.0)
    assert info["robots"]["pr2"]["idle"] == pytest.approx(0.5)
    assert info["robots"]["baxter"]["busy"] == pytest.approx(12.5)
    assert info["robots"]["youbot"] == {"busy": 0.0, "idle": 12.5, "behaviours": 0, "failed": 0}
    assert makespan_of(clean_tea_time()) == 12.5
    text = summary_table(info)
    assert "makespan: 12.50 s" in text and "youbot" in text


def test_summary_unfinished_attempt_busy_until_makespan():
    info = summary([ex("pr2", "A", 2.0, None)], makespan=10.0)
    assert info["robots"]["pr2"]["busy"] == pytest.approx(8.0)
