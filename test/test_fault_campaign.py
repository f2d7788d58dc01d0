"""The fault campaign in short form: a few randomised runs under each fault case, judged like the full one."""

import pytest

from multi_robot_task_tree.campaign import CASES, NEEDS_WORLD_CHECK, duplicates_of, run_campaign, summarise


def judge(outcomes) -> None:
    for outcome in outcomes:
        assert outcome.completed, f"{outcome.case} seed {outcome.seed} did not complete: {outcome.fault}"
        assert outcome.violations == [], f"{outcome.case} seed {outcome.seed}: {outcome.violations}"
        assert outcome.duplicates == 0 and outcome.lost == 0 and outcome.crashes == 0


@pytest.mark.slow
def test_short_fault_campaign_completes_without_duplicates_violations_or_loss():
    cases = [case for case in CASES if case not in NEEDS_WORLD_CHECK and CASES[case].sim == "kinematic"]
    outcomes = run_campaign(5, workers=2, seed=7, cases=cases)
    rows = summarise(outcomes)
    assert [r["case"] for r in rows] == cases
    judge(outcomes)
    kills = [o for o in outcomes if o.case in ("kill_one", "restart_one")]
    assert all(o.fault.get("victim") for o in kills)
    attacked = [o for o in outcomes if o.case in ("insider_spoof_handover", "flood")]
    assert attacked and all(o.fault["attacks"] for o in attacked)
    assert all(o.loop_period_ms for o in outcomes if o.case == "flood")  # the flooded robot reported its loop


@pytest.mark.slow
def test_short_fault_campaign_of_the_cases_the_world_check_decides():
    outcomes = run_campaign(3, workers=2, seed=7, cases=list(NEEDS_WORLD_CHECK))
    assert all(o.crashes == 0 for o in outcomes)
    assert any(o.fault.get("killed_at") is not None for o in outcomes if o.case == "kill_after_step")
    judge(outcomes)


@pytest.mark.slow
def test_a_stray_action_goal_run_in_pybullet():
    outcomes = run_campaign(1, workers=1, seed=7, cases=["stray_goal"])
    assert outcomes[0].fault["stray_goals"] >= 1  # the stray client did send goals while pr2 worked
    judge(outcomes)


def test_duplicate_counter_sees_sequential_and_overlapping_duplicates():
    once = [{"robot": "a", "behavior": "X", "start": 0, "end": 1}]
    assert duplicates_of(once) == 0
    assert duplicates_of(once + [{"robot": "b", "behavior": "X", "start": 2, "end": 3}]) == 1
    overlapping_failure = [{"robot": "b", "behavior": "X", "start": 0.5, "end": 0.8, "outcome": "failed"}]
    assert duplicates_of(once + overlapping_failure) == 1
    retry_after_failure = [{"robot": "b", "behavior": "X", "start": 2, "end": 3, "outcome": "failed"}]
    assert duplicates_of(once + retry_after_failure) == 0
