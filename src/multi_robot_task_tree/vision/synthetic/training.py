"""``train_vision``: render a labelled data set from the sim, train the SVM, save the model with metadata.

Each scene is rendered and cut into regions by the very code the pipeline runs (background, regions,
features), so training sees what detection will see; the renderer's segmentation names each region.
Scenes are rendered in worker processes (one :class:`~multi_robot_task_tree.vision.synthetic.dataset.Studio`
each); every scene's layout comes from its own seeded generator, so the data set, and the model, are
the same for a seed whatever the number of workers.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm import tqdm

from multi_robot_task_tree.errors import InputError, exit_on_input_error
from multi_robot_task_tree.vision.classifier import DEFAULT_THRESHOLD, ObjectClassifier
from multi_robot_task_tree.vision.features import FeatureExtractor, FeatureSettings
from multi_robot_task_tree.vision.model_file import VisionModel, default_model_path
from multi_robot_task_tree.vision.regions import RegionSettings, find_regions
from multi_robot_task_tree.vision.synthetic.dataset import TRAIN_STREAM, Studio, random_layout

DEFAULT_SCENES = 800

_studio: Studio | None = None
_extractor: FeatureExtractor | None = None


def _studio_for(settings: FeatureSettings) -> tuple[Studio, FeatureExtractor]:
    """This process's studio, made on first use (not in a pool initializer: a failing initializer makes
    multiprocessing respawn workers for ever instead of raising)."""
    global _studio, _extractor
    if _studio is None or _extractor is None or _extractor.settings != settings:
        _studio = Studio()
        _extractor = FeatureExtractor(settings)
    return _studio, _extractor


def scene_samples(args: tuple[int, int, int, FeatureSettings]) -> tuple[list[np.ndarray], list[str]]:
    """Feature vectors and labels of every region of one scene (seed, stream, index)."""
    seed, stream, index, settings = args
    studio, extractor = _studio_for(settings)
    rng = np.random.default_rng([seed, stream, index])
    layout = random_layout(rng, studio.optical_poses(), studio.camera)
    scene = studio.render(layout)
    background = studio.background(layout.pr2_base_y)
    features, labels = [], []
    for region in find_regions(scene.frame, background.foreground(scene.frame.depth), RegionSettings()):
        label, _ = scene.region_truth(region)
        if label is None:
            continue
        features.append(extractor(scene.frame, region))
        labels.append(label)
    return features, labels


def build_dataset(seed: int, scenes: int, workers: int, settings: FeatureSettings, stream: int = TRAIN_STREAM,
                  progress: bool = True) -> tuple[np.ndarray, list[str]]:
    tasks = [(seed, stream, i, settings) for i in range(scenes)]
    features: list[np.ndarray] = []
    labels: list[str] = []
    bar = tqdm(total=scenes, desc="rendering scenes", unit="scene", disable=not progress, file=sys.stderr)
    if workers <= 1:
        results = map(scene_samples, tasks)
        pool = None
    else:
        pool = multiprocessing.get_context("spawn").Pool(workers)
        results = pool.imap(scene_samples, tasks, chunksize=1)
    try:
        for f, lab in results:
            features.extend(f)
            labels.extend(lab)
            bar.update(1)
            bar.set_postfix(regions=len(labels))
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
    return np.array(features, dtype=np.float32), labels


def train(seed: int, scenes: int, workers: int, out: Path, threshold: float = DEFAULT_THRESHOLD, c: float = 10.0,
          progress: bool = True, settings: FeatureSettings | None = None) -> VisionModel:
    settings = settings or FeatureSettings()
    t0 = time.perf_counter()
    features, labels = build_dataset(seed, scenes, workers, settings, progress=progress)
    t1 = time.perf_counter()
    if progress:
        print(f"training the SVM on {len(labels)} regions ...", file=sys.stderr, flush=True)
    try:
        classifier = ObjectClassifier.fit(features, labels, seed=seed, c=c, threshold=threshold,
                                          groups=tuple(FeatureExtractor(settings).groups()))
    except ValueError as err:
        raise InputError(None, "--scenes", f"{scenes} scenes are not enough: {err}") from None
    t2 = time.perf_counter()
    metadata = {
        "seed": seed, "scenes": scenes, "samples": dict(sorted(Counter(labels).items())),
        "regions": RegionSettings().to_dict(), "svm": {"kernel": "rbf", "C": c, "gamma": "scale"},
        "threshold": threshold, "render_seconds": round(t1 - t0, 1), "fit_seconds": round(t2 - t1, 1),
    }
    model = VisionModel(classifier, settings, metadata)
    model.save(out)
    return model


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="train_vision",
        description="Render a labelled data set from the pybullet sim (random positions, yaws, lighting, arms; "
                    "objects alone and in clutter), train the vision node's SVM, save the model with metadata.",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the layouts and the SVM (default 0)")
    ap.add_argument("--out", type=Path, default=default_model_path(),
                    help=f"model file to write (default {default_model_path()})")
    ap.add_argument("--scenes", type=int, default=DEFAULT_SCENES, help=f"scenes to render (default {DEFAULT_SCENES})")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="rendering processes (default: up to 2); the result does not depend on it")
    ap.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD,
                    help=f"probability under which a region is 'unknown' (default {DEFAULT_THRESHOLD})")
    ap.add_argument("--C", dest="c", type=float, default=10.0, help="SVM regularisation (default 10)")
    ap.add_argument("--no-geometry", action="store_true",
                    help="HOG and colour only, without the metric size from depth (for comparison)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.scenes < 1:
            raise InputError(None, "--scenes", f"must be at least 1, got {args.scenes}")
        if args.workers < 1:
            raise InputError(None, "--workers", f"must be at least 1, got {args.workers}")
        if not 0.0 <= args.threshold < 1.0:
            raise InputError(None, "--threshold", f"must be in [0, 1), got {args.threshold}")
        t0 = time.perf_counter()
        settings = FeatureSettings(geometry=not args.no_geometry)
        model = train(args.seed, args.scenes, args.workers, args.out, args.threshold, args.c, not args.quiet, settings)
    except InputError as err:
        exit_on_input_error(err, "train_vision")
    size = args.out.stat().st_size
    samples = ", ".join(f"{k} {v}" for k, v in model.metadata["samples"].items())
    print(f"wrote {args.out} ({size / 1e6:.2f} MB) in {time.perf_counter() - t0:.0f} s: "
          f"{args.scenes} scenes, regions per class: {samples}")
    return 0
