"""The fault campaign in short form: 5 randomised runs under each fault case, judged like the full one."""

import pytest

from multi_robot_task_tree.campaign import CASES, duplicates_of, run_campaign, summarise


@pytest.mark.slow
def test_short_fault_campaign_completes_without_duplicates_violations_or_loss():
    outcomes = run_campaign(5, workers=2, seed=7)
    rows = summarise(outcomes)
    assert [r["case"] for r in rows] == list(CASES)
    for outcome in outcomes:
        assert outcome.completed, f"{outcome.case} seed {outcome.seed} did not complete: {outcome.fault}"
        assert outcome.violations == [], f"{outcome.case} seed {outcome.seed}: {outcome.violations}"
        assert outcome.duplicates == 0 and outcome.lost == 0
    kills = [o for o in outcomes if o.case in ("kill_one", "restart_one")]
    assert all(o.fault.get("victim") for o in kills)


def test_duplicate_counter_sees_sequential_and_overlapping_duplicates():
    once = [{"robot": "a", "behavior": "X", "start": 0, "end": 1}]
    assert duplicates_of(once) == 0
    assert duplicates_of(once + [{"robot": "b", "behavior": "X", "start": 2, "end": 3}]) == 1
    overlapping_failure = [{"robot": "b", "behavior": "X", "start": 0.5, "end": 0.8, "outcome": "failed"}]
    assert duplicates_of(once + overlapping_failure) == 1
    retry_after_failure = [{"robot": "b", "behavior": "X", "start": 2, "end": 3, "outcome": "failed"}]
    assert duplicates_of(once + retry_after_failure) == 0
