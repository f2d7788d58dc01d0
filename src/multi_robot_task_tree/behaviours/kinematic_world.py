"""The kinematic shared world: one world for all the kinematic robot processes of a run.

In pybullet mode the sim is the world: every robot's arm moves objects in it, and every robot can ask
it where an object is and who holds it. Kinematic mode gives its robots the same thing without a
simulator: a small JSON document holding where each object rests, where each arm rests, and each
robot's latest motion as a :class:`~multi_robot_task_tree.behaviours.motion.MotionPlan`. A plan is a
function of time, so any process evaluates the world at any moment without asking anyone: the world
is *read* by reading a file (cached: re-read only when it changed, one ``stat`` per look) and
*written* only when a motion starts or is cancelled, under a lock.

Why a file, not a server: nothing to start, stop or supervise, no socket that can hang a robot, the
kernel drops a dead writer's lock, and readers never wait: a writer replaces the whole document
atomically (write a temporary file, then rename it over the old one). It serves the processes of one
machine, which is what kinematic mode runs. :meth:`KinematicWorld.in_memory` is the same world for
robots that share one process (tests, benchmarks).

What happens when a robot dies mid-motion, defined to match the pybullet mode:

- killed (SIGKILL): its motion runs to its end, as the sim's action server goes on with a goal when
  the robot node that sent it dies: the arm is not the controller. The object ends at its place.
- stopped (the executor cancels, e.g. on SIGTERM or preemption): the arm stops where it is; an object
  it held drops straight down onto the table below the gripper, as a pybullet gripper that opens.
- restarted: the new process finds its arm still in the motion the killed one started, until it ends;
  a motion it asks for meanwhile is refused, as the sim's action server rejects a goal while it runs one.

The world refuses what the sim refuses: an unknown object, a robot whose arm is still in a motion, an
object held (or being picked) by another robot, an object or place out of the robot's reach. Reach is
the sim's (inverse kinematics on the robot's model, ``sim/reach.py``), worked out once when the world
is created for the scenario's positions and places, and only for robots and objects the sim has;
robots read it (:meth:`KinematicWorld.reaches`) to leave alone what they cannot reach, as the robot
node does in pybullet mode.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from ..errors import InputError
from ..geometry import Point, as_point
from ..objects import OBJECTS
from ..sim.robots import model_for
from ..tolerances import within_place_tolerance
from .motion import DEFAULT_ROBOT_SPEED, MotionModel, MotionPlan

WORLD_FORMAT = "multi_robot_task_tree/kinematic-world/1"


@dataclass(frozen=True)
class ArmRest:
    """Where a robot stands and where its arm rests between motions (home: where motions end)."""

    base: Point
    home: Point
    gripper: Point


class Store(Protocol):
    def read(self) -> dict: ...

    def update(self, change: Callable[[dict], None]) -> dict: ...


class MemoryStore:
    """The document in this process (robots that share one process)."""

    def __init__(self, doc: dict):
        self._doc = doc

    def read(self) -> dict:
        return self._doc

    def update(self, change: Callable[[dict], None]) -> dict:
        doc = json.loads(json.dumps(self._doc))  # change a copy: a failed change leaves the world as it was
        change(doc)
        self._doc = doc
        return doc


class FileStore:
    """The document in a file that every robot process of the run reads; writers take ``<file>.lock``.

    A look within ``max_age_s`` (wall) of the last ``stat`` reuses it: a robot's cycle asks the world
    once per leaf, and nothing a teammate writes (a motion starting) needs to be seen within
    milliseconds, the claims already keep two robots off one step. This process's own writes are
    seen at once.
    """

    def __init__(self, path: str | Path, max_age_s: float = 0.005):
        self.path = Path(path)
        self._lock_path = self.path.with_name(self.path.name + ".lock")
        self._signature: tuple | None = None
        self._doc: dict | None = None
        self.max_age_s = max_age_s
        self._checked = -math.inf

    def read(self) -> dict:
        now = time.monotonic()
        if self._doc is not None and now - self._checked < self.max_age_s:
            return self._doc
        self._checked = now
        try:
            st = os.stat(self.path)
        except OSError as err:
            if self._doc is not None:
                return self._doc  # the run's directory is going away at the end: keep the last state
            raise InputError(str(self.path), "", f"no kinematic world here ({err.strerror})") from None
        signature = (st.st_ino, st.st_mtime_ns, st.st_size)
        if signature != self._signature or self._doc is None:
            self._doc = self._load()
            self._signature = signature
        return self._doc

    def _load(self) -> dict:
        return self._parse(self._text())

    def _text(self) -> str:
        try:
            return self.path.read_text()
        except OSError as err:
            raise InputError(str(self.path), "", f"cannot read the kinematic world ({err.strerror})") from None

    def _parse(self, text: str) -> dict:
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as err:
            raise InputError(str(self.path), "", f"not JSON ({err.msg} at line {err.lineno})") from None
        if not isinstance(doc, dict) or doc.get("format") != WORLD_FORMAT:
            raise InputError(str(self.path), "format", f"not a kinematic world ({WORLD_FORMAT})")
        return doc

    def update(self, change: Callable[[dict], None]) -> dict:
        with open(self._lock_path, "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released by the kernel if this process dies holding it
            try:
                text = self._text()
                doc = self._parse(text)
                change(doc)
                new_text = json.dumps(doc)
                if new_text != text:  # a refused start changes nothing: no write, no new file for readers
                    self._write(new_text)
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
        self._doc, self._signature = doc, None
        return doc

    def _write(self, text: str) -> None:
        fd, tmp = tempfile.mkstemp(prefix=self.path.name + ".", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)  # json.dumps, not json.dump: dump encodes in pure Python, ~5x slower
            os.replace(tmp, self.path)  # atomic: a reader sees the old document or the new one
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise

    @staticmethod
    def create(path: str | Path, doc: dict) -> FileStore:
        store = FileStore(path)
        store.path.parent.mkdir(parents=True, exist_ok=True)
        store._write(json.dumps(doc))
        return store


def sim_reach(scenario: Any) -> dict[str, list[str] | None]:
    """Robot -> the objects whose position and place its arm reaches, by the sim's IK; None: not known.

    Only robots the sim has a model of are checked (pybullet is loaded only then), and only objects
    the sim has; any other object counts as reachable. The reach is over the scenario's table, as the sim
    refuses an object or place too near its edge. Remembered per layout (about a second of IK each), so a
    benchmark that runs one scenario many times pays once.
    """
    key = (tuple((r.name, tuple(r.base), None if r.can_do is None else tuple(r.can_do)) for r in scenario.robots),
           tuple((name, tuple(o.position), tuple(o.place)) for name, o in scenario.objects.items()),
           scenario.table)  # the sim's reach is over the scenario's table
    return {name: (None if objs is None else list(objs)) for name, objs in _sim_reach(key, scenario)}


_REACH_CACHE: dict[tuple, tuple] = {}


def _sim_reach(key: tuple, scenario: Any) -> tuple:
    if key not in _REACH_CACHE:
        _REACH_CACHE[key] = tuple((name, None if objs is None else tuple(objs))
                                  for name, objs in _sim_reach_now(scenario).items())
    return _REACH_CACHE[key]


def _sim_reach_now(scenario: Any) -> dict[str, list[str] | None]:
    robots = [r.name for r in scenario.robots]
    if not any(model_for(name) is not None for name in robots):
        return {name: None for name in robots}
    from ..sim.reach import reach_table  # pybullet: loaded only for robots the sim has

    table = reach_table(scenario)
    reach: dict[str, list[str] | None] = {}
    for name in robots:
        if model_for(name) is None:
            reach[name] = None
            continue
        reach[name] = sorted(obj for obj in scenario.objects if obj not in OBJECTS or all(
            (verdict := table.get((name, obj, field))) is not None and verdict.ok for field in ("position", "place")))
    return reach


def check_reach_covers(tree: Any, scenario: Any, reach: Mapping[str, list[str] | None]) -> None:
    """Raise InputError naming the first step that no robot both may do and can reach (as the sim refuses)."""
    for leaf in tree.leaves:
        able = [r.name for r in scenario.robots if scenario.can_do(r.name, leaf.label, leaf.obj)]
        if able and not any(reach.get(name) is None or leaf.obj in reach[name] for name in able):
            raise InputError(scenario.file, f"objects.{leaf.obj}",
                             f"{leaf.label}: no robot that may do it can reach it or its place "
                             f"({', '.join(able)} may; the sim's inverse kinematics says they cannot reach)")


def new_document(scenario: Any, model: MotionModel, t0: float | None = None, real_time_factor: float = 1.0,
                 reach: Mapping[str, list[str] | None] | None = None) -> dict:
    """The world at the start of a run: objects at their scenario positions, arms at their starts.

    ``t0`` (UNIX time) and ``real_time_factor`` define the run's clock for processes that open the
    world from its file: simulated time = (now - t0) * real_time_factor. ``reach``: robot -> the
    objects it can do (None or missing: no limit), e.g. :func:`sim_reach`.
    """
    reach = reach or {}
    return {
        "format": WORLD_FORMAT,
        "t0": t0,
        "real_time_factor": real_time_factor,
        "model": model.to_dict(),
        "objects": {name: {"resting": list(spec.position), "place": list(spec.place)}
                    for name, spec in scenario.objects.items()},
        "robots": {r.name: {"base": list(r.base), "home": list(r.gripper_start), "gripper": list(r.gripper_start),
                            "reach": reach.get(r.name)} for r in scenario.robots},
        "motions": {},
    }


class KinematicWorld:
    """The shared world as one process sees it (implements :class:`~multi_robot_task_tree.behaviours.world.World`)."""

    def __init__(self, store: Store, clock: Callable[[], float] | None = None):
        self.store = store
        doc = store.read()
        if clock is None:
            t0, factor = doc.get("t0"), float(doc.get("real_time_factor", 1.0))
            if t0 is None:
                raise ValueError("this world has no t0: pass the run's clock")
            clock = lambda: (time.time() - t0) * factor  # noqa: E731 - the run's clock, from its document
        self.clock = clock
        self._model_doc: object = None
        self._model: MotionModel | None = None
        # Parsed plans by robot, with the data they came from: a plan is parsed again only when its data
        # differ (compared by value, so a teammate's write, which re-reads every plan, re-parses one).
        self._plans: dict[str, tuple[object, MotionPlan]] = {}
        self._parsed_doc: object = None
        self._by_robot: dict[str, MotionPlan] = {}
        self._by_object: dict[str, MotionPlan] = {}

    # -- construction ----------------------------------------------------------------------------------
    @classmethod
    def create(cls, path: str | Path, scenario: Any, *, t0: float, real_time_factor: float = 1.0,
               robot_speed: float = DEFAULT_ROBOT_SPEED,
               reach: Mapping[str, list[str] | None] | None = None) -> KinematicWorld:
        """Write a new world for a run to ``path`` (what ``run_experiment`` does before starting robots).

        The motion model is the shipped calibration; robots it has no entry for move at ``robot_speed``.
        ``reach``: robot -> the objects it can do, e.g. :func:`sim_reach` (None: no limit).
        """
        doc = new_document(scenario, MotionModel.load(robot_speed=robot_speed), t0, real_time_factor, reach)
        return cls(FileStore.create(path, doc))

    @classmethod
    def for_points(cls, grippers: Mapping[str, Point], objects: Mapping[str, Point], clock: Callable[[], float],
                   model: MotionModel | None = None, places: Mapping[str, Point] | None = None,
                   bases: Mapping[str, Point] | None = None) -> KinematicWorld:
        """An in-memory world from bare points: robot -> gripper start (its home), object -> position."""
        places, bases = places or {}, bases or {}
        doc = {"format": WORLD_FORMAT, "t0": None, "real_time_factor": 1.0,
               "model": (model or MotionModel.load()).to_dict(),
               "objects": {name: {"resting": list(p), "place": list(places.get(name, p))} for name, p in objects.items()},
               "robots": {name: {"base": list(bases.get(name, g)), "home": list(g), "gripper": list(g), "reach": None}
                          for name, g in grippers.items()},
               "motions": {}}
        return cls(MemoryStore(doc), clock)

    @classmethod
    def open(cls, path: str | Path, clock: Callable[[], float] | None = None) -> KinematicWorld:
        """The world a run's robots share (``clock``: the run's; default: from the world's t0)."""
        return cls(FileStore(path), clock)

    @classmethod
    def in_memory(cls, scenario: Any, clock: Callable[[], float], model: MotionModel | None = None,
                  reach: Mapping[str, list[str] | None] | None = None) -> KinematicWorld:
        """A world for robots that share this process (``model``: default the shipped calibration)."""
        return cls(MemoryStore(new_document(scenario, model or MotionModel.load(), reach=reach)), clock)

    # -- reading ---------------------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock()

    @property
    def model(self) -> MotionModel:
        return self._model_in(self.store.read())

    def _model_in(self, doc: dict) -> MotionModel:
        if self._model is None or (doc["model"] is not self._model_doc and doc["model"] != self._model_doc):
            self._model = MotionModel.from_dict(doc["model"])
        self._model_doc = doc["model"]
        return self._model

    def _plan(self, robot: str, data: dict) -> MotionPlan:
        """``robot``'s motion from its data in a document, parsed once per distinct data."""
        cached = self._plans.get(robot)
        if cached is None or (cached[0] is not data and cached[0] != data):
            cached = self._plans[robot] = (data, MotionPlan.from_dict(data))
        return cached[1]

    @property
    def object_names(self) -> list[str]:
        return list(self.store.read()["objects"])

    @property
    def robot_names(self) -> list[str]:
        return list(self.store.read()["robots"])

    def _motions(self, doc: dict) -> dict[str, MotionPlan]:
        """Each robot's latest motion, parsed once per version of the document."""
        if self._parsed_doc is not doc:
            self._by_robot = {robot: self._plan(robot, data) for robot, data in doc["motions"].items()}
            self._by_object, self._parsed_doc = _latest_by_object(self._by_robot), doc
        return self._by_robot

    def _latest_motion_of(self, doc: dict, name: str) -> MotionPlan | None:
        self._motions(doc)
        return self._by_object.get(name)

    def object_position(self, name: str) -> Point | None:
        doc = self.store.read()
        entry = doc["objects"].get(name)
        if entry is None:
            return None
        resting = as_point(entry["resting"])
        motion = self._latest_motion_of(doc, name)
        return motion.object_at(self.clock(), resting) if motion is not None else resting

    def held_by(self, name: str) -> str | None:
        motion = self._latest_motion_of(self.store.read(), name)
        return motion.robot if motion is not None and motion.holding_at(self.clock()) else None

    def picking(self, name: str) -> str | None:
        motion = self._latest_motion_of(self.store.read(), name)
        if motion is None or self.clock() >= motion.end:
            return None
        return motion.robot

    def place_of(self, name: str) -> Point | None:
        entry = self.store.read()["objects"].get(name)
        return as_point(entry["place"]) if entry is not None else None

    def at_place(self, name: str) -> bool:
        position, place = self.object_position(name), self.place_of(name)
        if position is None or place is None or self.held_by(name) is not None:
            return False
        return within_place_tolerance(position, place)

    def arm(self, robot: str) -> ArmRest:
        entry = self.store.read()["robots"][robot]
        return ArmRest(as_point(entry["base"]), as_point(entry["home"]), as_point(entry["gripper"]))

    def reaches(self, robot: str, obj: str) -> bool:
        """Can ``robot``'s arm do ``obj`` (pick it where it lay at the start, put it at its place)?"""
        reach = self.store.read()["robots"][robot].get("reach")
        return reach is None or obj in reach

    def motion(self, robot: str) -> MotionPlan | None:
        """The robot's latest motion (running, finished or cut short), None before its first."""
        return self._motions(self.store.read()).get(robot)

    def gripper_position(self, robot: str) -> Point:
        doc = self.store.read()
        motion = self._motions(doc).get(robot)
        if motion is not None:
            return motion.gripper_at(self.clock())
        return as_point(doc["robots"][robot]["gripper"])

    def busy(self, robot: str) -> bool:
        motion = self.motion(robot)
        return motion is not None and self.clock() < motion.end

    # -- writing ---------------------------------------------------------------------------------------
    def start_motion(self, robot: str, obj: str, place: Point) -> MotionPlan | str:
        """Plan and start ``robot``'s PickAndPlace of ``obj`` to ``place`` now: the plan, or why not."""
        outcome: dict[str, MotionPlan | str] = {}

        def change(doc: dict) -> None:
            now = self.clock()
            refusal = self._refusal(doc, robot, obj, now)
            if refusal:
                outcome["result"] = refusal
                return
            self._settle(doc, now)
            rest = doc["robots"][robot]
            model = self._model_in(doc)
            plan = model.plan(robot, as_point(rest["base"]), self._gripper_in(doc, robot, now), obj,
                              as_point(doc["objects"][obj]["resting"]), as_point(place), as_point(rest["home"]), now)
            doc["motions"][robot] = plan.to_dict()
            outcome["result"] = plan

        self.store.update(change)
        return outcome["result"]

    def cancel_motion(self, robot: str, reason: str = "cancelled") -> MotionPlan | None:
        """Stop ``robot``'s motion now (the arm stays, a held object drops); the cut plan, if one ran."""
        outcome: dict[str, MotionPlan | None] = {"result": None}

        def change(doc: dict) -> None:
            data = doc["motions"].get(robot)
            if data is None:
                return
            plan, now = self._plan(robot, data), self.clock()
            if now >= plan.end:
                return
            resting = as_point(doc["objects"][plan.obj]["resting"])
            cut = plan.cut(now, reason, resting)
            doc["motions"][robot] = cut.to_dict()
            outcome["result"] = cut

        self.store.update(change)
        return outcome["result"]

    def _refusal(self, doc: dict, robot: str, obj: str, now: float) -> str:
        if robot not in doc["robots"]:
            return f"unknown robot {robot!r}; robots here: {', '.join(doc['robots'])}"
        if obj not in doc["objects"]:
            return f"unknown object {obj!r}; objects here: {', '.join(doc['objects'])}"
        motions = {r: self._plan(r, m) for r, m in doc["motions"].items()}
        mine = motions.get(robot)
        if mine is not None and now < mine.end:
            return f"{robot} is already running a motion"
        reach = doc["robots"][robot].get("reach")
        if reach is not None and obj not in reach:
            return f"{obj} or its place is out of reach of {robot}"
        for other, plan in motions.items():
            if other != robot and plan.obj == obj and now < plan.released_at and not math.isinf(plan.grasped_at):
                verb = "held" if plan.holding_at(now) else "being picked"
                return f"{obj} is {verb} by {other}"
        return ""

    def _gripper_in(self, doc: dict, robot: str, now: float) -> Point:
        data = doc["motions"].get(robot)
        return self._plan(robot, data).gripper_at(now) if data else as_point(doc["robots"][robot]["gripper"])

    def _settle(self, doc: dict, now: float) -> None:
        """Fold every finished motion into where objects and arms rest, before a new motion starts."""
        plans = {robot: self._plan(robot, data) for robot, data in doc["motions"].items()}
        latest = _latest_by_object(plans)
        for robot, plan in plans.items():
            if now < plan.end:
                continue
            doc["robots"][robot]["gripper"] = list(plan.gripper_at(plan.end))
            if latest[plan.obj] is plan:  # the object's latest motion says where it rests
                entry = doc["objects"][plan.obj]
                entry["resting"] = list(plan.object_at(plan.end, as_point(entry["resting"])))


def _latest_by_object(plans: Mapping[str, MotionPlan]) -> dict[str, MotionPlan]:
    """Each object's latest motion (the one that counts), of the robots' latest ``plans``."""
    by_object: dict[str, MotionPlan] = {}
    for plan in plans.values():
        if plan.obj not in by_object or plan.start > by_object[plan.obj].start:
            by_object[plan.obj] = plan
    return by_object


def world_summary(world: KinematicWorld) -> Mapping[str, dict]:
    """Every object's position, holder and whether it is at its place, now (for reports and tests)."""
    return {name: {"position": world.object_position(name), "held_by": world.held_by(name),
                   "at_place": world.at_place(name)} for name in world.object_names}
