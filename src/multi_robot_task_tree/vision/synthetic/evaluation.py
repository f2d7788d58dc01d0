"""``bench/vision_eval``: the pipeline measured on held-out rendered scenes.

Scenes: random layouts from the evaluation's own seed stream (never a training layout: training draws
from another stream), plus the shipped scenario layouts (config/scenarios/*.yaml) in the real sim
world, objects settled by physics. For each frame the pipeline's regions are scored against the
renderer's segmentation and the sim's object poses:

- labels: every region whose truth is definite (one object, or "unknown" for robot parts and merges);
  per-object precision and recall (recall over the objects with at least ``VISIBLE_PIXELS`` in view)
  and the confusion matrix;
- centroid error: the distance from a correctly labelled detection's position to the object's true
  centre, in cm;
- latency: the pipeline alone on frames already rendered (median and 95th percentile), with the
  rendering cost reported apart.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from multi_robot_task_tree.errors import InputError, exit_on_input_error
from multi_robot_task_tree.objects import OBJECTS
from multi_robot_task_tree.resources import package_dir
from multi_robot_task_tree.scenario import load_scenario
from multi_robot_task_tree.sim.world import World
from multi_robot_task_tree.vision.classifier import UNKNOWN
from multi_robot_task_tree.vision.empty_table import learn_empty_table
from multi_robot_task_tree.vision.model_file import default_model_path, load_model
from multi_robot_task_tree.vision.pipeline import VisionPipeline
from multi_robot_task_tree.vision.synthetic.dataset import (
    EVAL_STREAM,
    RenderedScene,
    SceneLayout,
    Studio,
    random_layout,
)
from multi_robot_task_tree.vision.synthetic.rendering import frame_from_camera

DEFAULT_SCENES = 200


@dataclass
class Tally:
    """Everything counted over the evaluation's frames."""

    classes: list[str]
    confusion: Counter = field(default_factory=Counter)  # (truth, predicted) -> regions
    ambiguous_regions: int = 0
    visible: Counter = field(default_factory=Counter)  # object -> frames in which it is in view
    found: Counter = field(default_factory=Counter)  # object -> frames in which a region of it was labelled it
    errors_cm: list[float] = field(default_factory=list)
    errors_by_object: dict[str, list[float]] = field(default_factory=dict)
    yaw_errors_deg: list[float] = field(default_factory=list)
    pipeline_s: list[float] = field(default_factory=list)
    stage_s: dict[str, list[float]] = field(default_factory=dict)
    render_s: list[float] = field(default_factory=list)
    frames: int = 0

    def add(self, scene: RenderedScene, pipeline: VisionPipeline, render_seconds: float) -> None:
        t0 = time.perf_counter()
        result = pipeline.process(scene.frame)
        self.pipeline_s.append(time.perf_counter() - t0)
        for stage in ("background", "regions", "localise", "features", "classify"):
            self.stage_s.setdefault(stage, []).append(getattr(result.times, stage))
        self.render_s.append(render_seconds)
        self.frames += 1
        visible = scene.visible_objects()
        self.visible.update(visible.keys())
        found: set[str] = set()
        for det in result.detections:
            truth, _ = scene.region_truth(det.region)
            if truth is None:
                self.ambiguous_regions += 1
                continue
            self.confusion[(truth, det.label)] += 1
            if truth == det.label and truth != UNKNOWN:
                centre, yaw = scene.truth[truth]
                error = 100.0 * math.dist(det.position, centre)
                self.errors_cm.append(error)
                self.errors_by_object.setdefault(truth, []).append(error)
                period = OBJECTS[truth].grasp_symmetry
                if period and not any(part.geom == "cylinder" for part in OBJECTS[truth].parts):
                    est = 2.0 * math.atan2(det.orientation[2], det.orientation[3])
                    diff = (est - yaw + period / 2) % period - period / 2
                    self.yaw_errors_deg.append(abs(math.degrees(diff)))
                if truth in visible:
                    found.add(truth)
        self.found.update(found)

    def report(self) -> dict:
        objects = [c for c in self.classes if c != UNKNOWN]
        labels = self.classes
        per_object = {}
        for name in objects:
            predicted = sum(self.confusion[(t, name)] for t in labels)
            correct = self.confusion[(name, name)]
            per_object[name] = {
                "precision": correct / predicted if predicted else None,
                "recall": self.found[name] / self.visible[name] if self.visible[name] else None,
                "regions_labelled": predicted, "in_view": self.visible[name], "found": self.found[name],
                "centroid_error_cm_mean": _mean(self.errors_by_object.get(name, [])),
            }
        total = sum(self.confusion.values())
        correct = sum(v for (t, p), v in self.confusion.items() if t == p)
        object_regions = sum(v for (t, _), v in self.confusion.items() if t != UNKNOWN)
        object_correct = sum(v for (t, p), v in self.confusion.items() if t == p and t != UNKNOWN)
        return {
            "frames": self.frames,
            "regions": total,
            "ambiguous_regions_not_scored": self.ambiguous_regions,
            "label_accuracy": correct / total if total else None,
            "object_label_accuracy": object_correct / object_regions if object_regions else None,
            "recall_in_view": sum(self.found.values()) / max(1, sum(self.visible.values())),
            "unknown_regions": _unknown_scores(self.confusion, labels),
            "per_object": per_object,
            "confusion": {"labels": labels,
                          "matrix": [[self.confusion[(t, p)] for p in labels] for t in labels]},
            "centroid_error_cm": {"mean": _mean(self.errors_cm), "p95": _pct(self.errors_cm, 95),
                                  "max": max(self.errors_cm) if self.errors_cm else None,
                                  "n": len(self.errors_cm)},
            "yaw_error_deg_boxes": {"mean": _mean(self.yaw_errors_deg), "p95": _pct(self.yaw_errors_deg, 95),
                                    "n": len(self.yaw_errors_deg)},
            "pipeline_latency_ms": {"median": _ms(_pct(self.pipeline_s, 50)), "p95": _ms(_pct(self.pipeline_s, 95)),
                                    "fps_at_median": 1.0 / _pct(self.pipeline_s, 50) if self.pipeline_s else None,
                                    "stage_medians": {k: _ms(_pct(v, 50)) for k, v in self.stage_s.items()}},
            "render_ms": {"median": _ms(_pct(self.render_s, 50)), "p95": _ms(_pct(self.render_s, 95))},
        }


def _unknown_scores(confusion: Counter, labels: list[str]) -> dict:
    """How well regions that are no known object (robot parts, distractors, merges) come out "unknown"."""
    truly = sum(confusion[(UNKNOWN, p)] for p in labels)
    called = sum(confusion[(t, UNKNOWN)] for t in labels)
    right = confusion[(UNKNOWN, UNKNOWN)]
    return {"regions": truly, "recall": right / truly if truly else None,
            "precision": right / called if called else None}


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else 1000.0 * seconds


def scenario_scenes(files: list[str]):
    """(scene, render seconds, background) for each shipped scenario, in the real sim world."""
    for file in files:
        scenario = load_scenario(file)
        with World(scenario) as world:
            robots = set(world.robot_names)
            robot_bodies = [b for b, n in world.body_names().items() if n in robots]
            t0 = time.perf_counter()
            cam = world.render_head_camera()
            seconds = time.perf_counter() - t0
            frame = frame_from_camera(cam, robot_bodies, table=world.table)
            bodies = {world.object_body(n): n for n in world.object_names}
            truth = {}
            for name, (pos, orn) in world.object_poses().items():
                truth[name] = (pos, 2.0 * math.atan2(orn[2], orn[3]))
            layout = SceneLayout([], pr2_base_y=float("nan"))
            background = learn_empty_table(frame.table, frame.intrinsics, frame.optical_pose)
            yield RenderedScene(layout, frame, cam.segmentation, bodies, truth), seconds, background


def evaluate(model_path: Path, scenes: int, seed: int, scenario_files: list[str], progress: bool = True) -> dict:
    model = load_model(model_path)
    classes = model.classifier.classes if UNKNOWN in model.classifier.classes else [*model.objects, UNKNOWN]
    tally = Tally(classes)
    studio = Studio()
    try:
        poses = studio.optical_poses()
        pipelines = {y: VisionPipeline(model, studio.background(y)) for y in poses}
        for index in tqdm(range(scenes), desc="held-out scenes", unit="scene", disable=not progress, file=sys.stderr):
            layout = random_layout(np.random.default_rng([seed, EVAL_STREAM, index]), poses, studio.camera)
            t0 = time.perf_counter()
            scene = studio.render(layout)
            tally.add(scene, pipelines[layout.pr2_base_y], time.perf_counter() - t0)
    finally:
        studio.close()
    random_report = tally.report()
    scenario_tally = Tally(classes)
    for scene, seconds, background in scenario_scenes(scenario_files):
        scenario_tally.add(scene, VisionPipeline(model, background), seconds)
    return {
        "model": str(model_path), "model_metadata": model.metadata, "seed": seed,
        "held_out_scenes": random_report,
        "shipped_scenarios": {"files": scenario_files, **scenario_tally.report()},
    }


def _fmt(value, pattern: str = "{:.3f}") -> str:
    return "-" if value is None else pattern.format(value)


def print_table(report: dict, out=sys.stdout) -> None:
    for title, key in (("held-out random scenes", "held_out_scenes"), ("shipped scenarios", "shipped_scenarios")):
        r = report[key]
        print(f"\n== {title}: {r['frames']} frames, {r['regions']} regions scored "
              f"({r['ambiguous_regions_not_scored']} ambiguous not scored) ==", file=out)
        print(f"{'object':<12} {'precision':>9} {'recall':>7} {'in view':>8} {'err cm':>7}", file=out)
        for name, row in r["per_object"].items():
            print(f"{name:<12} {_fmt(row['precision']):>9} {_fmt(row['recall']):>7} {row['in_view']:>8} "
                  f"{_fmt(row['centroid_error_cm_mean'], '{:.2f}'):>7}", file=out)
        labels = r["confusion"]["labels"]
        short = [lab[:6] for lab in labels]
        print("confusion (rows: truth, columns: label)", file=out)
        print(" " * 12 + " ".join(f"{s:>6}" for s in short), file=out)
        for lab, row in zip(labels, r["confusion"]["matrix"], strict=True):
            print(f"{lab:<12}" + " ".join(f"{v:>6}" for v in row), file=out)
        u = r["unknown_regions"]
        print(f"{'(unknown)':<12} {_fmt(u['precision']):>9} {_fmt(u['recall']):>7} {u['regions']:>8}   "
              "regions that are no known object: robot parts, distractors, merges", file=out)
        c, lat, ren = r["centroid_error_cm"], r["pipeline_latency_ms"], r["render_ms"]
        print(f"labels correct: {_fmt(r['label_accuracy'])} (object regions: {_fmt(r['object_label_accuracy'])}); "
              f"objects in view found: {_fmt(r['recall_in_view'])}", file=out)
        print(f"centroid error: mean {_fmt(c['mean'], '{:.2f}')} cm, p95 {_fmt(c['p95'], '{:.2f}')} cm, "
              f"max {_fmt(c['max'], '{:.2f}')} cm over {c['n']} detections", file=out)
        y = r["yaw_error_deg_boxes"]
        print(f"yaw error (box-shaped objects): mean {_fmt(y['mean'], '{:.1f}')} deg, "
              f"p95 {_fmt(y['p95'], '{:.1f}')} deg", file=out)
        print(f"pipeline latency per frame: median {_fmt(lat['median'], '{:.1f}')} ms, "
              f"p95 {_fmt(lat['p95'], '{:.1f}')} ms ({_fmt(lat['fps_at_median'], '{:.0f}')} frames/s); "
              f"rendering (apart): median {_fmt(ren['median'], '{:.0f}')} ms, p95 {_fmt(ren['p95'], '{:.0f}')} ms",
              file=out)
        stages = ", ".join(f"{k} {_fmt(v, '{:.1f}')}" for k, v in lat.get("stage_medians", {}).items())
        print(f"  stage medians (ms): {stages}", file=out)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vision_eval", description=(
        "Evaluate the vision pipeline on held-out rendered scenes (layouts never used in training) and on the "
        "shipped scenarios: per-object precision/recall, confusion matrix, centroid error, latency."))
    ap.add_argument("--model", type=Path, default=default_model_path(), help="model file (default: the shipped one)")
    ap.add_argument("--scenes", type=int, default=DEFAULT_SCENES, help=f"held-out scenes (default {DEFAULT_SCENES})")
    ap.add_argument("--seed", type=int, default=0, help="seed of the held-out layouts (default 0)")
    ap.add_argument("--json", type=Path, default=package_dir() / "bench" / "results" / "vision_eval.json",
                    help="where to write the figures as JSON (default bench/results/vision_eval.json)")
    ap.add_argument("--no-scenarios", action="store_true", help="skip the shipped scenario layouts")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    files = [] if args.no_scenarios else sorted(glob.glob(str(package_dir() / "config" / "scenarios" / "*.yaml")))
    try:
        if args.scenes < 0:
            raise InputError(None, "--scenes", f"must be at least 0, got {args.scenes}")
        report = evaluate(args.model, args.scenes, args.seed, files, progress=not args.quiet)
    except InputError as err:
        exit_on_input_error(err, "vision_eval")
    print_table(report)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2))
    print(f"\nwrote {args.json}")
    return 0
