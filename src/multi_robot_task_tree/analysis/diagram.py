"""Timing diagrams of runs, drawn from bags, in the form of the paper's figures.

Two figures, each with one column per bag (e.g. tea_time_1..3 side by side):

* **timing**: one panel per robot, one row per behaviour node, a coloured bar per phase of the node on
  that robot over time (inactive, active = level over the threshold, held by a teammate, running here,
  done on the team), the makespan marked across the panels; under them, when the bag has the robots'
  events, the **conversation**: a message sequence chart of the claims, grants, denials and dones
  between the robots over the same time axis (one lifeline per robot; an arrow leaves its sender when
  the message was sent and reaches its receiver when the receiver recorded it);
* **activation**: per robot, the activation level (with the threshold) and the activation potential of
  each behaviour node over time. Levels span orders of magnitude (0 at rest, tens once accumulated)
  while the threshold is 0.1: the level axis is symmetric-log, linear up to the threshold and
  logarithmic above it, so the threshold line sits clear of both zero and the top.

Each column labels its own rows (side by side, bags with different trees keep their labels). Times
are simulated seconds from the run's start. Only matplotlib's object API with the Agg canvas is used
(no pyplot state, no display needed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from multi_robot_task_tree.analysis.bag import BagRun
from multi_robot_task_tree.analysis.snapshot import PHASE_COLOURS, NodePhase
from multi_robot_task_tree.robot.events import Event, EventKind

PHASE_NAMES = {
    NodePhase.INACTIVE: "inactive",
    NodePhase.ACTIVE: "active (level over threshold)",
    NodePhase.PEER: "held by a teammate",
    NodePhase.RUNNING: "running here",
    NodePhase.DONE: "done",
}
COLUMN_WIDTH_IN = 6.0
DPI = 100
TIME_LABEL = "simulated time (s)"
MAKESPAN_COLOUR = "#b2182b"
# the conversation's messages: colour per kind of message
MESSAGE_COLOURS = {"claim": "#4c72b0", "grant": "#2ca02c", "deny": "#d62728", "done": "#4d4d4d"}


@dataclass
class DiagramInfo:
    """What was written: for callers to report and tests to check."""

    path: Path
    width_px: int
    height_px: int
    panels: int  # data panels (axes) in the figure, the conversation charts not counted
    rows: int
    columns: int


def _robots(runs: Sequence[BagRun]) -> list[str]:
    return sorted({robot for run in runs for robot in run.robots})


def _node_ids(run: BagRun, all_nodes: bool) -> list[str]:
    return [n.id for n in run.tree.nodes if all_nodes or n.is_leaf]


def _horizon(run: BagRun) -> float:
    return max(run.duration, run.makespan, 1e-3)


def _save(fig: Figure, path: str | Path, panels: int, rows: int, columns: int) -> DiagramInfo:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    canvas = FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    width, height = canvas.get_width_height()
    return DiagramInfo(path, int(width), int(height), panels, rows, columns)


def _mark_makespan(ax, run: BagRun, label: bool) -> None:
    """A line at the makespan (the last step's end); its figure on the top panel."""
    if not run.executions:
        return
    span = run.makespan
    ax.axvline(span, color=MAKESPAN_COLOUR, linewidth=1.2, linestyle="--", zorder=3)
    if label:
        text = f"makespan {span:.2f} s" + ("" if run.completed else " (task not completed)")
        ax.annotate(text, (span, 1.0), xycoords=("data", "axes fraction"), xytext=(-4, 3),
                    textcoords="offset points", ha="right", va="bottom", fontsize=8, color=MAKESPAN_COLOUR)


def timing_figure(runs: Sequence[BagRun], all_nodes: bool = False) -> tuple[Figure, int]:
    """The timing diagram (and the conversation under it); returns the figure and its data panels."""
    robots = _robots(runs)
    rows_per_panel = max(len(_node_ids(run, all_nodes)) for run in runs)
    panel_h = 0.32 * rows_per_panel + 0.9
    talk = any(run.events for run in runs)
    talk_h = 0.45 * len(robots) + 0.8 if talk else 0.0
    fig = Figure(figsize=(COLUMN_WIDTH_IN * len(runs) + 1.6, panel_h * len(robots) + talk_h + 1.4),
                 layout="constrained")
    ratios = [panel_h] * len(robots) + ([talk_h] if talk else [])
    axes = fig.subplots(len(ratios), len(runs), squeeze=False, sharex="col",
                        gridspec_kw={"height_ratios": ratios})
    for col, run in enumerate(runs):
        ids = _node_ids(run, all_nodes)
        for row, robot in enumerate(robots):
            ax = axes[row][col]
            _phase_axes(ax, run, ids, robot, top=row == 0, bottom=row == len(robots) - 1 and not talk)
            _phase_bars(ax, run, ids, robot)
        if talk:
            ax = axes[len(robots)][col]
            conversation(ax, run, robots)
            _mark_makespan(ax, run, label=False)
            ax.set_xlabel(TIME_LABEL)
    handles: list = [Patch(facecolor=PHASE_COLOURS[p], label=PHASE_NAMES[p]) for p in NodePhase]
    handles.append(Line2D([], [], color=MAKESPAN_COLOUR, linestyle="--", label="makespan"))
    if talk:
        handles += [Line2D([], [], color=c, marker=">", markersize=5, label=f"{kind} message")
                    for kind, c in MESSAGE_COLOURS.items()]
    columns = max(1, min(len(handles), int(fig.get_figwidth() / 1.9)))
    fig.legend(handles=handles, loc="outside lower center", ncol=columns, fontsize=8, frameon=False)
    return fig, len(robots) * len(runs)


def _phase_axes(ax, run: BagRun, ids: list[str], robot: str, top: bool, bottom: bool) -> None:
    """One robot's panel of one run: a row per node (labelled, every column its own: the trees may
    differ), the run's title on the top panel, the time axis's label on the bottom one, the makespan."""
    ax.set_xlim(0.0, _horizon(run))
    ax.set_ylim(-0.5, len(ids) - 0.5)
    ax.set_yticks(range(len(ids)))
    ax.set_yticklabels([run.tree.by_id[i].label for i in ids], fontsize=8)
    ax.invert_yaxis()
    ax.grid(axis="x", color="#cccccc", linewidth=0.5)
    ax.set_axisbelow(True)
    if top:
        ax.set_title(run.name + (" (cut short)" if run.truncated else ""), fontsize=10, pad=14)
    ax.set_ylabel(robot, fontsize=10, fontweight="bold")
    if bottom:
        ax.set_xlabel(TIME_LABEL)
    _mark_makespan(ax, run, label=top)


def _phase_bars(ax, run: BagRun, ids: list[str], robot: str) -> None:
    """A bar per stretch of one phase of each node on the robot (or a note: no state messages)."""
    lines = run.timelines.get(robot)
    if not lines:
        ax.text(0.5, 0.5, f"no state messages from {robot}", transform=ax.transAxes, ha="center", va="center")
        return
    horizon = _horizon(run)
    for y, node_id in enumerate(ids):
        line = lines[node_id]
        for phase in NodePhase:
            spans = [(s, e - s) for s, e, p in line.segments(until=horizon) if p is phase and e > s]
            if spans:
                ax.broken_barh(spans, (y - 0.38, 0.76), facecolors=PHASE_COLOURS[phase], edgecolor="none")


@dataclass(frozen=True)
class Message:
    """One arrow of the conversation: who told whom what, when it left and when it was recorded."""

    kind: str  # claim, grant, deny, done
    sender: str
    receiver: str
    sent: float
    received: float
    label: str = ""


def _short(label: str) -> str:
    """``PickAndPlace(Cup)`` -> ``Cup``."""
    cut = label.find("(")
    return label[cut + 1:-1] if cut > 0 and label.endswith(")") else label


def messages_of(events: Sequence[Event]) -> list[Message]:
    """The arrows a run's events prove: a claim reaches each teammate when it answers it; the answer
    (grant or deny) reaches the claimant when it acts on it (its START, or LOST for a denied claim);
    a done reaches a teammate when it records PEER_DONE."""
    by_claim: dict[tuple[str, int], list[Event]] = {}  # (claimant, claim id) -> its events and the answers
    dones: dict[tuple[str, str], list[Event]] = {}  # (robot, leaf) -> its DONEs
    for e in events:
        if e.claim and e.kind in (EventKind.GRANT, EventKind.DENY):
            by_claim.setdefault((e.peer, e.claim), []).append(e)
        elif e.claim and e.kind in (EventKind.CLAIM, EventKind.START, EventKind.LOST):
            by_claim.setdefault((e.robot, e.claim), []).append(e)
        if e.kind is EventKind.DONE:
            dones.setdefault((e.robot, e.node), []).append(e)
    out: list[Message] = []
    for (claimant, _), group in by_claim.items():
        claim = next((e for e in group if e.kind is EventKind.CLAIM), None)
        settled = next((e for e in group if e.robot == claimant and e.kind in (EventKind.START, EventKind.LOST)), None)
        for e in group:
            if e.kind not in (EventKind.GRANT, EventKind.DENY):
                continue
            if claim is not None:
                out.append(Message("claim", claimant, e.robot, claim.time, e.time, _short(e.label or e.node)))
            answer = settled.time if settled is not None and settled.time >= e.time else e.time
            out.append(Message(e.kind.value, e.robot, claimant, e.time, answer,
                               e.reason if e.kind is EventKind.DENY else ""))
    for e in events:
        if e.kind is not EventKind.PEER_DONE:
            continue
        sent = [d for d in dones.get((e.peer, e.node), []) if d.time <= e.time]
        if sent:
            out.append(Message("done", e.peer, e.robot, sent[-1].time, e.time, _short(e.label or e.node)))
    return sorted(out, key=lambda m: (m.sent, m.kind))


def conversation(ax, run: BagRun, robots: Sequence[str]) -> None:
    """The message sequence chart of one run on ``ax``: a lifeline per robot, an arrow per message,
    a marker where a robot started (square), lost a claim (x) or presumed a teammate gone (red x)."""
    lane = {robot: i for i, robot in enumerate(robots)}
    ax.set_xlim(0.0, _horizon(run))
    ax.set_ylim(len(robots) - 0.4, -0.6)
    ax.set_yticks(range(len(robots)))
    ax.set_yticklabels(robots, fontsize=8)
    ax.set_ylabel("conversation", fontsize=9)
    ax.grid(axis="x", color="#dddddd", linewidth=0.5)
    for y in lane.values():
        ax.axhline(y, color="#999999", linewidth=0.8, zorder=1)
    if not run.events:
        ax.text(0.5, 0.5, "no events in this bag", transform=ax.transAxes, ha="center", va="center", fontsize=8)
        return
    for m in messages_of(run.events):
        if m.sender not in lane or m.receiver not in lane:
            continue
        # arcs bend to the left of their travel, so a claim and its answer (milliseconds apart: one
        # vertical line on a run's time axis) show as two arrows, one each way
        ax.annotate("", xy=(m.received, lane[m.receiver]), xytext=(m.sent, lane[m.sender]),
                    arrowprops={"arrowstyle": "->", "color": MESSAGE_COLOURS[m.kind], "linewidth": 0.9,
                                "shrinkA": 0, "shrinkB": 0, "connectionstyle": "arc3,rad=0.25"}, zorder=3)
        if m.kind in ("claim", "deny") and m.label:
            ax.text(m.sent, lane[m.sender] + (-0.12 if lane[m.receiver] > lane[m.sender] else 0.12), m.label,
                    fontsize=6, color=MESSAGE_COLOURS[m.kind], ha="center",
                    va="bottom" if lane[m.receiver] > lane[m.sender] else "top", zorder=4)
    for e in run.events:
        if e.robot not in lane:
            continue
        if e.kind is EventKind.START:
            ax.plot(e.time, lane[e.robot], marker="s", markersize=4, color=PHASE_COLOURS[NodePhase.RUNNING], zorder=4)
        elif e.kind is EventKind.LOST:
            ax.plot(e.time, lane[e.robot], marker="x", markersize=5, color="#555555", zorder=4)
        elif e.kind is EventKind.PEER_GONE:
            ax.plot(e.time, lane[e.robot], marker="x", markersize=7, color="#d62728", zorder=4)
            ax.text(e.time, lane[e.robot] + 0.15, f"{e.peer} gone", fontsize=6, color="#d62728", va="top")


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
        horizon = _horizon(run)
        for r, robot in enumerate(robots):
            for k, quantity in enumerate(("level", "potential")):
                ax = axes[2 * r + k][col]
                ax.set_xlim(0.0, horizon)
                ax.grid(color="#dddddd", linewidth=0.5)
                if 2 * r + k == 0:
                    ax.set_title(run.name + (" (cut short)" if run.truncated else ""), fontsize=10)
                what = f"activation level\n(log above {run.threshold:g})" if quantity == "level" else "potential"
                ax.set_ylabel(f"{robot}\n{what}", fontsize=9)
                if 2 * r + k == 2 * len(robots) - 1:
                    ax.set_xlabel(TIME_LABEL)
                if quantity == "level" and run.threshold > 0:
                    ax.set_yscale("symlog", linthresh=run.threshold, linscale=1.0)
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
                    ax.axhline(run.threshold, color="black", linestyle="--", linewidth=0.9)
                    ax.annotate(f"threshold {run.threshold:g}", (0.0, run.threshold), xytext=(3, 2),
                                textcoords="offset points", fontsize=7, va="bottom")
                    ax.set_ylim(bottom=0.0)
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
