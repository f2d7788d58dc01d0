"""The trained model on disk: classifier, feature settings and metadata, with clear errors when it is wrong.

The file is a joblib pickle of a plain dict ``{"format", "metadata", "classifier", "threshold"}``. A
pickle runs code when loaded, so load only model files you made or trust (the shipped one is made by
``train_vision``). A missing, corrupt or foreign file, one made with another scikit-learn version, or
one made for other objects (another list of names, or the same names with other shapes or colours) is
an :class:`~multi_robot_task_tree.errors.InputError` naming the file and the command that rebuilds it.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import joblib
import sklearn

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.resources import package_file
from multi_robot_task_tree.sim.objects import OBJECTS
from multi_robot_task_tree.vision.classifier import ObjectClassifier
from multi_robot_task_tree.vision.features import FeatureSettings

MODEL_FORMAT = "multi_robot_task_tree/vision-model/1"
MODEL_ENV = "MRTT_VISION_MODEL"


def default_model_path() -> Path:
    """``config/vision/model.joblib`` in the package (``$MRTT_VISION_MODEL`` overrides)."""
    override = os.environ.get(MODEL_ENV)
    return Path(override) if override else package_file("config", "vision", "model.joblib")


def rebuild_command(path: str | Path) -> str:
    return f"./rosenv rosrun multi_robot_task_tree train_vision --out {path}"


def object_digest(names: list[str] | None = None) -> str:
    """sha256 of the objects' names, parts and colours: a model only fits the objects it was trained on."""
    names = list(OBJECTS) if names is None else names
    text = json.dumps([[n, repr(OBJECTS[n].parts), OBJECTS[n].colour] for n in names if n in OBJECTS])
    return hashlib.sha256(text.encode()).hexdigest()


def library_versions() -> dict[str, str]:
    import cv2
    import numpy
    import pybullet

    return {"scikit-learn": sklearn.__version__, "numpy": numpy.__version__, "opencv": cv2.__version__,
            "pybullet": str(pybullet.getAPIVersion()), "joblib": joblib.__version__}


@dataclass
class VisionModel:
    classifier: ObjectClassifier
    features: FeatureSettings
    metadata: dict = field(default_factory=dict)
    file: str | None = None

    @property
    def objects(self) -> list[str]:
        return self.classifier.objects

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        metadata = dict(self.metadata)
        metadata["features"] = self.features.to_dict()
        metadata["objects"] = self.objects
        metadata["object_digest"] = object_digest(self.objects)
        metadata["libraries"] = library_versions()
        payload = {"format": MODEL_FORMAT, "metadata": metadata, "classifier": self.classifier.model,
                   "threshold": self.classifier.threshold}
        tmp = path.with_name(path.name + ".tmp")
        joblib.dump(payload, tmp, compress=3)
        os.replace(tmp, path)
        self.metadata = metadata
        self.file = str(path)


def load_model(path: str | Path | None = None, objects: list[str] | None = None) -> VisionModel:
    """Load and check a model file; ``objects``: names the caller needs it to know (e.g. a scenario's)."""
    path = Path(path) if path is not None else default_model_path()
    file = str(path)
    rebuild = f"rebuild it with: {rebuild_command(path)}"
    if not path.is_file():
        raise InputError(file, "", f"no vision model file here; {rebuild}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", sklearn.exceptions.InconsistentVersionWarning)
            payload = joblib.load(path)
    except sklearn.exceptions.InconsistentVersionWarning as err:
        raise InputError(file, "", f"made with another scikit-learn version ({err.original_sklearn_version}; "
                                   f"this is {sklearn.__version__}); {rebuild}") from None
    except Exception as err:  # noqa: BLE001 - any unpickling failure means the file is not a usable model
        raise InputError(file, "", f"not a readable vision model (corrupt or truncated: "
                                   f"{type(err).__name__}: {err}); {rebuild}") from None
    if not isinstance(payload, dict) or payload.get("format") != MODEL_FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise InputError(file, "format", f"not a vision model of format {MODEL_FORMAT!r} (found {found!r}); {rebuild}")
    metadata = payload.get("metadata") or {}
    try:
        features = FeatureSettings.from_dict(metadata["features"])
        classifier = ObjectClassifier(payload["classifier"], payload["threshold"])
        model_objects = classifier.objects
    except (KeyError, TypeError, AttributeError) as err:
        raise InputError(file, "metadata", f"incomplete vision model ({err}); {rebuild}") from None
    libraries = metadata.get("libraries", {})
    if libraries.get("scikit-learn") != sklearn.__version__:
        raise InputError(file, "metadata.libraries", f"made with scikit-learn {libraries.get('scikit-learn')}, "
                                                     f"this is {sklearn.__version__}; {rebuild}")
    unknown = [name for name in model_objects if name not in OBJECTS]
    if unknown:
        raise InputError(file, "metadata.objects", f"made for other objects: {', '.join(unknown)} are not sim "
                                                   f"objects; {rebuild}")
    if metadata.get("object_digest") != object_digest(model_objects):
        raise InputError(file, "metadata.object_digest", "made for other objects: the sim's objects have changed "
                                                         f"shape or colour since it was trained; {rebuild}")
    missing = [name for name in (objects or []) if name not in model_objects]
    if missing:
        raise InputError(file, "metadata.objects", f"made for other objects: it does not know {', '.join(missing)} "
                                                   f"(it knows {', '.join(model_objects)}); {rebuild}")
    return VisionModel(classifier, features, metadata, file)
