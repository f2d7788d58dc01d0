"""Timing diagrams of runs, drawn from bags, in the form of the paper's figures.

Two figures, each with one column per bag (e.g. tea_time_1..3 side by side):

* **timing**: one panel per robot, one row per behaviour node, a coloured bar per phase of the node on
  that robot over time (inactive, active = level over the threshold, held by a teammate, running here,
  done on the team);
* **activation**: per robot, the activation level (with the threshold) and the activation potential of
  each behaviour node over time.

Only matplotlib's object API with the Agg canvas is used (no pyplot state, no display needed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from multi_robot_task_tree.analysis.bag import BagRun
from multi_robot_task_tree.analysis.snapshot import PHASE_COLOURS, NodePhase

PHASE_NAMES = {
    NodePhase.INACTIVE: "inactive",
    NodePhase.ACTIVE: "active (level over threshold)",
    NodePhase.PEER: "held by a teammate",
    NodePhase.RUNNING: "running here",
    NodePhase.DONE: "done",
}
COLUMN_WIDTH_IN = 6.0
DPI = 100


@dataclass
class DiagramInfo:
    """What was written: for callers to report and tests to check."""

    path: Path
    width_px: int
    height_px: int
    panels: int  # data panels (axes) in the figure
    rows: int
    columns: int


def _robots(runs: Sequence[BagRun]) -> list[str]:
    return sorted({robot for run in runs for robot in run.robots})


def _node_ids(run: BagRun, all_nodes: bool) -> list[str]:
    return [n.id for n in run.tree.nodes if all_nodes or n.is_leaf]


def _save(fig: Figure, path: str | Path, panels: int, rows: int, columns: int) -> DiagramInfo:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    canvas = FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    width, height = canvas.get_width_height()
    return DiagramInfo(path, int(width), int(height), panels, rows, columns)


def timing_figure(runs: Sequence[BagRun], all_nodes: bool = False) -> tuple[Figure, int]:
    """The timing diagram; returns the figure and its number of data panels."""
    robots = _robots(runs)
    rows_per_panel = max(len(_node_ids(run, all_nodes)) for run in runs)
    panel_h = 0.32 * rows_per_panel + 0.9
    fig = Figure(figsize=(COLUMN_WIDTH_IN * len(runs) + 1.6, panel_h * len(robots) + 1.4), layout="constrained")
    axes = fig.subplots(len(robots), len(runs), squeeze=False)
    for col, run in enumerate(runs):
        ids = _node_ids(run, all_nodes)
        labels = [run.tree.by_id[i].label for i in ids]
        horizon = max(run.duration, run.makespan, 1e-3)
        for row, robot in enumerate(robots):
            ax = axes[row][col]
            ax.set_xlim(0.0, horizon)
            ax.set_ylim(-0.5, len(ids) - 0.5)
            ax.set_yticks(range(len(ids)))
            ax.set_yticklabels(labels if col == 0 else [""] * len(ids), fontsize=8)
            ax.invert_yaxis()
            ax.grid(axis="x", color="#cccccc", linewidth=0.5)
            ax.set_axisbelow(True)
            if row == 0:
                ax.set_title(run.name + (" (cut short)" if run.truncated else ""), fontsize=10)
            if col == 0:
                ax.set_ylabel(robot, fontsize=10, fontweight="bold")
            if row == len(robots) - 1:
                ax.set_xlabel("time (s)")
            lines = run.timelines.get(robot)
            if not lines:
                ax.text(0.5, 0.5, f"no state messages from {robot}", transform=ax.transAxes, ha="center", va="center")
                continue
            for y, node_id in enumerate(ids):
                line = lines[node_id]
                for phase in NodePhase:
                    spans = [(s, e - s) for s, e, p in line.segments(until=horizon) if p is phase and e > s]
                    if spans:
                        ax.broken_barh(spans, (y - 0.38, 0.76), facecolors=PHASE_COLOURS[phase], edgecolor="none")
    handles = [Patch(facecolor=PHASE_COLOURS[p], label=PHASE_NAMES[p]) for p in NodePhase]
    columns = max(1, min(len(handles), int(fig.get_figwidth() / 1.9)))
    fig.legend(handles=handles, loc="outside lower center", ncol=columns, fontsize=8, frameon=False)
    return fig, len(robots) * len(runs)


def activation_figure(runs: Sequence[BagRun], all_nodes: bool = False) -> tuple[Figure, int]:
    """Level (with threshold) and potential per node over time; two panels per robot per bag."""
    robots = _robots(runs)
    fig = Figure(figsize=(COLUMN_WIDTH_IN * len(runs) + 1.6, 2.2 * 2 * len(robots) + 1.6), layout="constrained")
    axes = fig.subplots(2 * len(robots), len(runs), squeeze=False, sharex="col")
    palette = [
        "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
        "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
    ]  # fmt: skip
    legend: dict[str, object] = {}
    for col, run in enumerate(runs):
        ids = _node_ids(run, all_nodes)
        horizon = max(run.duration, run.makespan, 1e-3)
        for r, robot in enumerate(robots):
            for k, quantity in enumerate(("level", "potential")):
                ax = axes[2 * r + k][col]
                ax.set_xlim(0.0, horizon)
                ax.grid(color="#dddddd", linewidth=0.5)
                if 2 * r + k == 0:
                    ax.set_title(run.name + (" (cut short)" if run.truncated else ""), fontsize=10)
                if col == 0:
                    ax.set_ylabel(f"{robot}\nactivation {quantity}", fontsize=9)
                if 2 * r + k == 2 * len(robots) - 1:
                    ax.set_xlabel("time (s)")
                lines = run.timelines.get(robot)
                if not lines:
                    ax.text(0.5, 0.5, f"no state messages from {robot}", transform=ax.transAxes, ha="center")
                    continue
                for j, node_id in enumerate(ids):
                    line = lines[node_id]
                    values = line.levels if quantity == "level" else line.potentials
                    (artist,) = ax.plot(
                        line.times, values, drawstyle="steps-post", linewidth=1.1, color=palette[j % len(palette)]
                    )
                    legend.setdefault(line.label, artist)
                if quantity == "level":
                    ax.axhline(run.threshold, color="black", linestyle="--", linewidth=0.8)
    if legend:
        columns = max(1, min(len(legend), int(fig.get_figwidth() / 2.2)))
        fig.legend(list(legend.values()), list(legend), loc="outside lower center", ncol=columns,
                   fontsize=8, frameon=False)  # fmt: skip
    return fig, 2 * len(robots) * len(runs)


def save_timing_diagram(runs: Sequence[BagRun], path: str | Path, all_nodes: bool = False) -> DiagramInfo:
    if not runs:
        raise ValueError("no runs to draw")
    fig, panels = timing_figure(runs, all_nodes)
    return _save(fig, path, panels, len(_robots(runs)), len(runs))


def save_activation_diagram(runs: Sequence[BagRun], path: str | Path, all_nodes: bool = False) -> DiagramInfo:
    if not runs:
        raise ValueError("no runs to draw")
    fig, panels = activation_figure(runs, all_nodes)
    return _save(fig, path, panels, 2 * len(_robots(runs)), len(runs))
