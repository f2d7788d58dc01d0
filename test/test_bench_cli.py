"""Every benchmark CLI: ``--help`` prints its usage and exits 0 without starting anything, and the flags
speak the product's words (``--real-time-factor``, ``--loop-hz``; ``--wall-loop-hz`` where a rate is in
cycles per wall second), not the old ``--speed``/``--rate``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
MODULES = ["allocation", "decision_latency", "loop_cost", "robot", "run_all", "scale", "sim_parts",
           "simulated_team", "simulator", "traffic"]
SCRIPTS = ["calibrate_motion", "fault_campaign", "paper_experiments", "run_all", "vision_eval"]
OLD = re.compile(r"--(speeds?|rates?)\b")


def check(cmd: list[str], name: str, tmp_path: Path) -> None:
    result = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60,
                            env={**os.environ, "TMPDIR": str(tmp_path)})
    assert result.returncode == 0, result.stderr[-2000:]
    assert "usage:" in result.stdout and name in result.stdout, result.stdout
    assert not OLD.search(result.stdout), OLD.search(result.stdout)
    assert list(tmp_path.iterdir()) == [], "--help should make nothing"


@pytest.mark.parametrize("name", MODULES)
def test_bench_module_help_exits_0_in_the_products_words(name, tmp_path):
    check([sys.executable, "-m", f"bench.{name}", "--help"], name, tmp_path)


@pytest.mark.parametrize("name", SCRIPTS)
def test_bench_script_help_exits_0_in_the_products_words(name, tmp_path):
    check([str(REPO / "bench" / name), "--help"], name, tmp_path)


def test_bench_usage_lines_use_the_flags_the_clis_take():
    for path in sorted((REPO / "bench").iterdir()):
        if path.is_file() and path.name != "schedule.py" and (path.suffix == ".py" or not path.suffix):
            assert not OLD.search(path.read_text()), f"{path.name}: {OLD.search(path.read_text())}"
