"""Timing and activation diagrams (analysis/diagram.py): files exist, have the panels, are not blank."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.image import imread
from synthetic_bags import scripted_states, write_bag

from multi_robot_task_tree.analysis.bag import read_bag
from multi_robot_task_tree.analysis.diagram import (
    COLUMN_WIDTH_IN,
    DPI,
    PHASE_COLOURS,
    save_activation_diagram,
    save_timing_diagram,
    timing_figure,
)
from multi_robot_task_tree.analysis.snapshot import NodePhase
from multi_robot_task_tree.analysis.timeline import Execution
from multi_robot_task_tree.tree.loader import load_task

pytestmark = pytest.mark.slow  # matplotlib figures

ROOT = Path(__file__).resolve().parents[1]


def ex(robot, obj, start, end):
    return Execution(robot, f"PickAndPlace({obj})", obj, start, end)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Three bags like tea_time_1..3: the same task, a different split of work each time."""
    tree = load_task(str(ROOT / "config/tasks/tea_time.yaml"))
    folder = tmp_path_factory.mktemp("bags")
    scripts = [
        [ex("pr2", "Cup", 0.5, 4), ex("baxter", "Left_Bread", 0.5, 4), ex("pr2", "Sugar", 4, 7),
         ex("baxter", "Lettuce", 4, 8), ex("pr2", "Tea", 7, 10), ex("baxter", "Right_Bread", 8, 12)],
        [ex("baxter", "Cup", 0.5, 3), ex("pr2", "Left_Bread", 0.5, 5), ex("baxter", "Sugar", 3, 6),
         ex("pr2", "Meat", 5, 8), ex("baxter", "Tea", 6, 9), ex("pr2", "Right_Bread", 9, 11)],
        [ex("pr2", "Cup", 0.5, 4), ex("baxter", "Left_Bread", 0.5, 3), ex("baxter", "Lettuce", 3, 6),
         ex("pr2", "Sugar", 4, 7), ex("baxter", "Tea", 6, 9), ex("pr2", "Right_Bread", 7, 10)],
    ]  # fmt: skip
    out = []
    for i, script in enumerate(scripts, start=1):
        states = scripted_states(tree, script, ["pr2", "baxter"], rate_hz=10.0)
        out.append(read_bag(write_bag(folder / f"tea_time_{i}.bag", states)))
    return out


def image(path: Path) -> np.ndarray:
    pixels = imread(str(path))
    return pixels[..., :3] if pixels.ndim == 3 else pixels


def colour_fraction(pixels: np.ndarray, hex_colour: str) -> float:
    rgb = np.array([int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return float(np.mean(np.all(np.abs(pixels - rgb) < 0.02, axis=-1)))


def test_timing_diagram_three_bags_side_by_side(runs, tmp_path):
    info = save_timing_diagram(runs, tmp_path / "timing.png")
    assert info.path.is_file()
    assert (info.rows, info.columns, info.panels) == (2, 3, 6)
    pixels = image(info.path)
    assert pixels.shape[:2] == (info.height_px, info.width_px)
    assert info.width_px == pytest.approx((COLUMN_WIDTH_IN * 3 + 1.6) * DPI, abs=2)
    assert pixels.std() > 0.1  # not blank
    # Every phase colour is drawn, the running and done bars in quantity.
    for phase in NodePhase:
        assert colour_fraction(pixels, PHASE_COLOURS[phase]) > 0.001, phase
    assert colour_fraction(pixels, PHASE_COLOURS[NodePhase.RUNNING]) > 0.03
    # Each of the three columns carries bars (its own run), not only the first.
    thirds = np.array_split(pixels, 3, axis=1)
    assert all(colour_fraction(part, PHASE_COLOURS[NodePhase.DONE]) > 0.05 for part in thirds)


def test_timing_figure_axes_rows_are_behaviours(runs):
    fig, panels = timing_figure(runs[:1])
    axes = fig.get_axes()
    assert panels == 2 and len(axes) == 2
    labels = [t.get_text() for t in axes[0].get_yticklabels()]
    assert labels == [leaf.label for leaf in runs[0].tree.leaves]
    assert [ax.get_ylabel() for ax in axes] == ["baxter", "pr2"]
    # The running bars drawn on pr2's panel add up to pr2's execution time; done bars exist on both.
    total = sum(e.duration for e in runs[0].executions if e.robot == "pr2")
    assert bar_length(axes[1], PHASE_COLOURS[NodePhase.RUNNING]) == pytest.approx(total, abs=0.25)
    assert bar_length(axes[0], PHASE_COLOURS[NodePhase.DONE]) > 0


def bar_length(ax, colour: str) -> float:
    """Total width (seconds) of the bars of one colour on an axis."""
    total = 0.0
    for coll in ax.collections:
        if np.allclose(coll.get_facecolor()[0][:3], to_rgb(colour)):
            total += sum(path.get_extents().width for path in coll.get_paths())
    return total


def test_activation_diagram(runs, tmp_path):
    info = save_activation_diagram(runs[:2], tmp_path / "activation.png")
    assert (info.rows, info.columns, info.panels) == (4, 2, 8)
    pixels = image(info.path)
    assert pixels.shape[:2] == (info.height_px, info.width_px)
    assert pixels.std() > 0.05
    assert info.width_px == pytest.approx((COLUMN_WIDTH_IN * 2 + 1.6) * DPI, abs=2)


def test_all_nodes_adds_rows(runs, tmp_path):
    few = save_timing_diagram(runs[:1], tmp_path / "leaves.png")
    many = save_timing_diagram(runs[:1], tmp_path / "all.png", all_nodes=True)
    assert many.height_px > few.height_px


def test_bags_with_different_robots(runs, tmp_path):
    tree = runs[0].tree
    states = scripted_states(tree, [ex("youbot", "Cup", 0.5, 3)], ["youbot"], rate_hz=10.0)
    solo = read_bag(write_bag(tmp_path / "solo.bag", states))
    info = save_timing_diagram([runs[0], solo], tmp_path / "mixed.png")
    assert (info.rows, info.columns) == (3, 2)  # baxter, pr2, youbot; empty panels say so
    assert image(info.path).std() > 0.1


def test_no_runs_is_an_error(tmp_path):
    with pytest.raises(ValueError):
        save_timing_diagram([], tmp_path / "x.png")
