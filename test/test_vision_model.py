"""The vision model file and its trainer: every way a model file can be wrong is a clear error naming the
file and the command that rebuilds it; ``train_vision`` is deterministic for a seed, whatever the number
of worker processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import joblib
import numpy as np
import pytest
import sklearn

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.objects import OBJECT_NAMES
from multi_robot_task_tree.vision.classifier import UNKNOWN, ObjectClassifier
from multi_robot_task_tree.vision.features import FeatureSettings
from multi_robot_task_tree.vision.model_file import (
    MODEL_FORMAT,
    VisionModel,
    default_model_path,
    load_model,
    object_digest,
)

pytestmark = pytest.mark.slow  # trains and loads models

ROOT = Path(__file__).resolve().parents[1]
TRAIN = [sys.executable, str(ROOT / "scripts" / "train_vision")]


def tiny_model(path: Path, classes=(*OBJECT_NAMES, UNKNOWN)) -> Path:
    """A real (if useless) SVM over random features, saved the way train_vision saves one."""
    rng = np.random.default_rng(0)
    labels = [c for c in classes for _ in range(6)]
    features = rng.normal(size=(len(labels), 8)) + np.repeat(np.arange(len(classes)), 6)[:, None]
    VisionModel(ObjectClassifier.fit(features, labels, seed=0), FeatureSettings(), {"seed": 0}).save(path)
    return path


def expect_error(path: Path, *fragments: str, **kwargs) -> InputError:
    with pytest.raises(InputError) as info:
        load_model(path, **kwargs)
    text = str(info.value)
    assert str(path) in text and f"train_vision --out {path}" in text, text
    for fragment in fragments:
        assert fragment in text, text
    return info.value


def test_a_saved_model_loads_with_its_metadata(tmp_path):
    model = load_model(tiny_model(tmp_path / "m.joblib"))
    assert model.objects == sorted(OBJECT_NAMES)
    meta = model.metadata
    assert meta["objects"] == model.objects and meta["object_digest"] == object_digest(model.objects)
    assert meta["libraries"]["scikit-learn"] == sklearn.__version__ and "opencv" in meta["libraries"]
    assert FeatureSettings.from_dict(meta["features"]) == FeatureSettings()


def test_a_missing_model_names_the_file_and_the_rebuild_command(tmp_path):
    expect_error(tmp_path / "nowhere" / "model.joblib", "no vision model file")


@pytest.mark.parametrize("content", [b"", b"not a model at all\n" * 10, None], ids=["empty", "text", "truncated"])
def test_a_corrupt_model_is_refused(tmp_path, content):
    path = tmp_path / "m.joblib"
    if content is None:
        data = tiny_model(tmp_path / "good.joblib").read_bytes()
        content = data[: len(data) // 2]
    path.write_bytes(content)
    expect_error(path, "not a readable vision model")


def test_a_pickle_that_is_no_vision_model_is_refused(tmp_path):
    path = tmp_path / "m.joblib"
    joblib.dump({"format": "something/else", "weights": [1, 2]}, path)
    expect_error(path, MODEL_FORMAT, "something/else")
    joblib.dump([1, 2, 3], path)
    expect_error(path, "not a vision model")


def test_a_model_for_other_objects_is_refused(tmp_path):
    path = tiny_model(tmp_path / "m.joblib")
    payload = joblib.load(path)
    payload["metadata"]["object_digest"] = "0" * 64  # same names, other shapes or colours
    joblib.dump(payload, path)
    expect_error(path, "made for other objects", "changed shape or colour")
    expect_error(tiny_model(tmp_path / "teapot.joblib", ("Cup", "Teapot", UNKNOWN)), "made for other objects",
                 "Teapot")
    expect_error(tiny_model(tmp_path / "few.joblib", ("Cup", "Tea", UNKNOWN)), "does not know Sugar",
                 objects=["Cup", "Sugar"])


def test_a_model_from_another_scikit_learn_is_refused(tmp_path):
    path = tiny_model(tmp_path / "m.joblib")
    payload = joblib.load(path)
    payload["metadata"]["libraries"]["scikit-learn"] = "0.24.2"
    joblib.dump(payload, path)
    expect_error(path, "scikit-learn 0.24.2", sklearn.__version__)


def test_the_shipped_model_fits_the_sims_objects():
    # fails when sim/objects.py changed after training: the message says how to rebuild
    model = load_model(default_model_path(), objects=list(OBJECT_NAMES))
    assert set(model.objects) == set(OBJECT_NAMES)
    assert default_model_path().stat().st_size < 5_000_000


def test_train_vision_help_and_bad_arguments():
    out = subprocess.run([*TRAIN, "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    for option in ("--seed", "--out", "--scenes", "--workers"):
        assert option in out.stdout
    bad = subprocess.run([*TRAIN, "--scenes", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--scenes: must be at least 1" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_training_is_deterministic_for_a_seed_whatever_the_workers(tmp_path):
    env = dict(os.environ)
    runs = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}.joblib"
        runs.append(subprocess.Popen([*TRAIN, "--seed", "3", "--scenes", "10", "--workers", str(workers),
                                      "--out", str(out)], env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True))
    outputs = [run.communicate(timeout=240) for run in runs]
    for run, (stdout, stderr) in zip(runs, outputs, strict=True):
        assert run.returncode == 0, stderr[-2000:]
        assert "wrote" in stdout
        assert "rendering scenes" in stderr  # tqdm progress
    a, b = (load_model(tmp_path / f"w{w}.joblib") for w in (1, 2))
    assert a.metadata["samples"] == b.metadata["samples"]
    probe = np.random.default_rng(1).normal(size=(20, len(a.classifier.model[0].mean_)))
    assert np.array_equal(a.classifier.model.predict_proba(probe), b.classifier.model.predict_proba(probe))
