"""What every benchmark shares: the machine stamp, result files, progress lines, tables, statistics.

A figure without the machine, the date and the commit that produced it cannot be compared with anything,
so :func:`write_result` stamps every result file the same way.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "bench" / "results"


# --- the stamp -----------------------------------------------------------------------------------------
def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict:
    """nproc, CPU model, memory and the software the figures depend on."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 0
    mem_kb = 0
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_kb = int(line.split()[1])
    except OSError:
        pass
    import zmq

    # The machine may be shared: the load average says how much else ran while the figures were taken.
    load = [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else [0.0, 0.0, 0.0]
    return {"nproc": cores, "cpu_model": cpu_model(), "mem_total_mb": mem_kb // 1024, "loadavg": load,
            "kernel": platform.release(), "python": platform.python_version(), "zmq": zmq.zmq_version(),
            "pyzmq": zmq.__version__}


def git_commit() -> dict:
    """The commit the figures were measured on, and whether the working tree had changes.

    Changes under ``bench/results`` do not count: they are figures, not measured code, and
    ``bench/run_all`` rewrites them one benchmark after another.

    ``MRTT_BENCH_COMMIT`` names the commit when the measured code is a clean export of it (e.g. a
    ``git archive`` on ``PYTHONPATH``) rather than this working tree.
    """
    exported = os.environ.get("MRTT_BENCH_COMMIT")
    if exported:
        return {"commit": exported, "dirty": False}
    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=10,
                                  check=False).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return {"commit": git("rev-parse", "HEAD") or "unknown",
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)bench/results"))}


def stamp() -> dict:
    import multi_robot_task_tree

    # Where the measured code was imported from (a snapshot of the commit, or the working tree).
    package = str(Path(multi_robot_task_tree.__file__).resolve().parent)
    return {"machine": machine(), "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            **git_commit(), "package": package}


def write_result(name: str, params: dict, results: object, out_dir: Path | None = None,
                 extra: dict | None = None, argv: list[str] | None = None) -> Path:
    """Write ``<out_dir>/<name>.json`` with the stamp, the command, the parameters and the results.

    ``argv``: the benchmark's own arguments (default: this process's), for the command that reproduces it.
    """
    out_dir = Path(out_dir) if out_dir is not None else RESULTS
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.json"
    args = [a for a in (sys.argv[1:] if argv is None else argv) if a != "--quiet"]
    if "--out-dir" in args:
        i = args.index("--out-dir")
        del args[i:i + 2]
    command = " ".join(["./rosenv python -m", f"bench.{name}", *args])
    doc = {"benchmark": name, **stamp(), "command": command, "params": params, **(extra or {}), "results": results}
    path.write_text(json.dumps(doc, indent=1, default=_jsonable) + "\n")
    return path


def _jsonable(value: object) -> object:
    if isinstance(value, set | frozenset | tuple):
        return sorted(value) if isinstance(value, set | frozenset) else list(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


# --- progress ------------------------------------------------------------------------------------------
class Progress:
    """One line per finished item on stderr: count, what it was, elapsed time and a rough ETA."""

    def __init__(self, total: int, name: str, quiet: bool = False):
        self.total, self.name, self.quiet = total, name, quiet
        self.done = 0
        self.started = time.monotonic()

    def step(self, what: str) -> None:
        self.done += 1
        if self.quiet:
            return
        elapsed = time.monotonic() - self.started
        eta = elapsed / self.done * (self.total - self.done)
        print(f"[{self.name} {self.done}/{self.total}] {what}  ({elapsed:.0f} s, ~{eta:.0f} s left)",
              file=sys.stderr, flush=True)


# --- tables --------------------------------------------------------------------------------------------
def table(headers: Sequence[str], rows: Iterable[Sequence[object]], markdown: bool = False) -> str:
    """A plain-text (or Markdown) table; numbers right-aligned."""
    cells = [[_cell(v) for v in row] for row in rows]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(headers)]
    numeric = [all(_is_number(r[i]) for r in cells) and bool(cells) for i in range(len(headers))]

    def line(values: Sequence[str]) -> str:
        parts = [v.rjust(w) if numeric[i] else v.ljust(w) for i, (v, w) in enumerate(zip(values, widths, strict=True))]
        return ("| " + " | ".join(parts) + " |") if markdown else "  ".join(parts).rstrip()

    if markdown:
        rule = "|" + "|".join(("-" * (w + 1) + ":") if numeric[i] else ("-" * (w + 2))
                              for i, w in enumerate(widths)) + "|"
    else:
        rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(list(headers)), rule] + [line(r) for r in cells])


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        magnitude = abs(value)
        if magnitude >= 100 or value == 0:
            return f"{value:.0f}"
        if magnitude >= 10:
            return f"{value:.1f}"
        if magnitude >= 0.1:
            return f"{value:.2f}"
        return f"{value:.3g}"
    return str(value)


def _is_number(text: str) -> bool:
    if text == "-":
        return True
    try:
        float(text.rstrip("%x"))
        return True
    except ValueError:
        return False


# --- statistics ----------------------------------------------------------------------------------------
def percentile(values: Sequence[float], q: float) -> float:
    """Linear-interpolated percentile (q in 0..100); NaN for no values."""
    data = sorted(values)
    if not data:
        return math.nan
    pos = (len(data) - 1) * q / 100.0
    low, high = math.floor(pos), math.ceil(pos)
    return data[low] + (data[high] - data[low]) * (pos - low)


def mean(values: Iterable[float | None]) -> float:
    """The mean of the values that are there (None: a robot that measured nothing); NaN for none."""
    data = [v for v in values if v is not None]
    return sum(data) / len(data) if data else math.nan


def loglog_slope(xs: Sequence[float], ys: Sequence[float]) -> float:
    """Least-squares slope of log(y) on log(x): the exponent k of y ~ x**k."""
    points = [(math.log(x), math.log(y)) for x, y in zip(xs, ys, strict=True) if x > 0 and y > 0]
    if len(points) < 2:
        return math.nan
    mx = sum(p[0] for p in points) / len(points)
    my = sum(p[1] for p in points) / len(points)
    var = sum((p[0] - mx) ** 2 for p in points)
    return sum((p[0] - mx) * (p[1] - my) for p in points) / var if var else math.nan


def growth_name(slope: float) -> str:
    """Name an observed log-log slope: O(1), O(n), O(n^2), ... (to the nearest half)."""
    if math.isnan(slope):
        return "?"
    half = round(slope * 2) / 2
    if half <= 0.0:
        return "O(1)"
    if half == 1.0:
        return "O(n)"
    return f"O(n^{half:g})"
