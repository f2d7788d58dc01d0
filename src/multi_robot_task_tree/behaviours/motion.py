"""The kinematic model of a PickAndPlace: the pybullet motion's phases, timed as pybullet times them.

Kinematic mode exists to predict what the team does in the simulator, so its PickAndPlace follows the
pybullet motion (``sim/pick_and_place.py``) phase by phase:

    approach -> grasp -> lift -> carry -> place -> retreat (to the robot's home: its scenario
    ``gripper_start``, where the pybullet arm parks after every motion)

Each phase lasts ``fixed_s + per_m_s * distance``, the distance being the phase's own (approach: from
where the gripper is to the object; carry: from the object to the point beside the place where the
arm pauses; retreat: from the place home). The numbers per robot come from pybullet: the calibration
(``bench/calibrate_motion``) runs the motion for many positions, fits each phase and writes
``config/motion/pick_and_place.json``, which names the command that regenerates it and the fit's errors.
A robot the calibration has no entry for (a kind the sim does not have) moves in straight lines at
``robot_speed`` and spends ``grasp_s`` grasping and releasing: the paper's kinematic robots.

Where the gripper is matters beyond looks: a free robot's potential is its distance to each object, so
the allocation depends on where a finished motion leaves the gripper (home, as in pybullet).

Pure Python (the calibration file is plain JSON); a :class:`MotionPlan` is data, so the shared
kinematic world can store it and any process can evaluate it at any time.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..errors import InputError
from ..geometry import Point, as_point
from ..resources import package_file
from ..sim.robots import base_yaw, model_for

PHASES = ("approach", "grasp", "lift", "carry", "place", "retreat")
MODEL_FORMAT = "multi_robot_task_tree/motion-model/1"
MODEL_ENV = "MRTT_MOTION_MODEL"
CALIBRATE_COMMAND = "./rosenv python bench/calibrate_motion"
DEFAULT_ROBOT_SPEED = 0.1  # m/s: the paper's simulated robots
DEFAULT_GRASP_S = 0.5


def default_model_path() -> Path:
    """``config/motion/pick_and_place.json`` in the package (``$MRTT_MOTION_MODEL`` overrides)."""
    override = os.environ.get(MODEL_ENV)
    return Path(override) if override else package_file("config", "motion", "pick_and_place.json")


def _lerp(a: Point, b: Point, t: float) -> Point:
    return (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t)


def right_of(base: Point) -> Point:
    """Unit vector to the robot's right: the sim's robots face the table square to its edge."""
    yaw = base_yaw(base)
    return (math.sin(yaw), -math.cos(yaw), 0.0)


# -- timing ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PhaseTiming:
    """A phase lasts ``fixed_s + per_m_s * distance`` simulated seconds (never less than 0)."""

    fixed_s: float = 0.0
    per_m_s: float = 0.0

    def duration(self, distance: float) -> float:
        return max(0.0, self.fixed_s + self.per_m_s * distance)


@dataclass(frozen=True)
class RobotTiming:
    """One robot kind's phases, and where its tool is relative to the object while it works."""

    phases: Mapping[str, PhaseTiming]
    pause_right_m: float = 0.0  # the carry first aims this far to the robot's right of the place
    grasp_above_m: float = 0.0  # tool above the object's centre at the grasp
    lift_m: float = 0.0  # tool raised this much above the grasp while carrying

    @classmethod
    def straight_lines(cls, speed: float = DEFAULT_ROBOT_SPEED, grasp_s: float = DEFAULT_GRASP_S) -> RobotTiming:
        """Straight lines at ``speed`` m/s, ``grasp_s`` to close and again to open the gripper."""
        if speed <= 0:
            raise ValueError(f"robot speed must be > 0 m/s, got {speed}")
        if grasp_s < 0:
            raise ValueError(f"grasp time must be >= 0 s, got {grasp_s}")
        per_m = 1.0 / speed
        return cls({"approach": PhaseTiming(0.0, per_m), "grasp": PhaseTiming(grasp_s), "lift": PhaseTiming(),
                    "carry": PhaseTiming(0.0, per_m), "place": PhaseTiming(grasp_s),
                    "retreat": PhaseTiming(0.0, per_m)})

    def to_dict(self) -> dict:
        return {"phases": {name: {"fixed_s": t.fixed_s, "per_m_s": t.per_m_s} for name, t in self.phases.items()},
                "pause_right_m": self.pause_right_m, "grasp_above_m": self.grasp_above_m, "lift_m": self.lift_m}

    @classmethod
    def from_dict(cls, data: object, file: str | None = None, path: str = "") -> RobotTiming:
        if not isinstance(data, Mapping) or not isinstance(data.get("phases"), Mapping):
            raise InputError(file, path, "a robot's timing must be a mapping with 'phases'")
        phases = {}
        for name in PHASES:
            entry = data["phases"].get(name)
            where = f"{path}.phases.{name}"
            if not isinstance(entry, Mapping):
                raise InputError(file, where, "missing: every phase needs fixed_s and per_m_s")
            try:
                phases[name] = PhaseTiming(float(entry.get("fixed_s", 0.0)), float(entry.get("per_m_s", 0.0)))
            except (TypeError, ValueError):
                raise InputError(file, where, "fixed_s and per_m_s must be numbers") from None
            if not all(math.isfinite(v) for v in (phases[name].fixed_s, phases[name].per_m_s)):
                raise InputError(file, where, "fixed_s and per_m_s must be finite")
        try:
            extras = {key: float(data.get(key, 0.0)) for key in ("pause_right_m", "grasp_above_m", "lift_m")}
        except (TypeError, ValueError):
            raise InputError(file, path, "pause_right_m, grasp_above_m and lift_m must be numbers") from None
        return cls(phases, **extras)


# -- plans -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PhaseSpan:
    """The gripper goes from ``origin`` to ``target`` between ``start`` and ``end`` (simulated seconds)."""

    phase: str
    start: float
    end: float
    origin: Point
    target: Point

    def at(self, t: float) -> Point:
        if self.end <= self.start:
            return self.target
        return _lerp(self.origin, self.target, max(0.0, min(1.0, (t - self.start) / (self.end - self.start))))


@dataclass(frozen=True)
class MotionPlan:
    """One PickAndPlace as data: where the gripper and the object are at any time.

    The object rests where it was until ``grasped_at``, hangs ``grasp_offset`` below the gripper until
    ``released_at``, then rests at ``place`` (or, for a motion cut short while holding it, at ``drop``).
    """

    robot: str
    obj: str
    place: Point
    spans: tuple[PhaseSpan, ...]
    grasped_at: float
    released_at: float
    grasp_offset: float = 0.0  # the object's centre is this far below the tool while held
    outcome: str = ""  # "" while it runs to plan; the reason once it was cut short (see cut)
    drop: Point | None = None

    @property
    def start(self) -> float:
        return self.spans[0].start

    @property
    def end(self) -> float:
        return self.spans[-1].end

    @property
    def succeeds(self) -> bool:
        return not self.outcome

    def phase_at(self, t: float) -> str | None:
        """The phase under way at ``t``; None before the start and after the end."""
        for span in self.spans:
            if span.start <= t < span.end:
                return span.phase
        return None

    def gripper_at(self, t: float) -> Point:
        for span in self.spans:
            if t < span.end:
                return span.at(t)
        return self.spans[-1].target

    def holding_at(self, t: float) -> bool:
        return self.grasped_at <= t < self.released_at

    def object_at(self, t: float, resting: Point) -> Point:
        """The object's centre at ``t``, ``resting`` being where it lay when the motion started."""
        if t < self.grasped_at:
            return resting
        if t < self.released_at:
            g = self.gripper_at(t)
            return (g[0], g[1], g[2] - self.grasp_offset)
        return self.drop if self.drop is not None else self.place

    def cut(self, t: float, reason: str, resting: Point) -> MotionPlan:
        """The motion stopped at ``t`` (cancelled): the arm stays where it is, a held object drops below it.

        ``resting``: where the object lay when the motion started (its height is the table's).
        """
        t = max(t, self.start)
        if t >= self.end:
            return self
        here = self.gripper_at(t)
        spans = tuple(s for s in self.spans if s.start < t)
        spans = spans[:-1] + (replace(spans[-1], end=t, target=here),) if spans else (
            PhaseSpan(self.spans[0].phase, t, t, here, here),)
        drop = None
        if self.holding_at(t):
            drop = (here[0], here[1], resting[2])
        released = min(self.released_at, t)
        grasped = self.grasped_at if self.grasped_at <= t else math.inf
        return replace(self, spans=spans, grasped_at=grasped, released_at=released if grasped <= t else math.inf,
                       outcome=reason, drop=drop)

    # -- as data (the shared world stores plans) -------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"robot": self.robot, "object": self.obj, "place": list(self.place),
                "spans": [[s.phase, s.start, s.end, list(s.origin), list(s.target)] for s in self.spans],
                "grasped_at": _finite(self.grasped_at), "released_at": _finite(self.released_at),
                "grasp_offset": self.grasp_offset, "outcome": self.outcome,
                "drop": list(self.drop) if self.drop is not None else None}

    @classmethod
    def from_dict(cls, data: Mapping) -> MotionPlan:
        return cls(str(data["robot"]), str(data["object"]), as_point(data["place"]),
                   tuple(PhaseSpan(str(p), float(a), float(b), as_point(o), as_point(g)) for p, a, b, o, g in data["spans"]),
                   _infinite(data["grasped_at"]), _infinite(data["released_at"]), float(data["grasp_offset"]),
                   str(data["outcome"]), as_point(data["drop"]) if data.get("drop") is not None else None)


def _finite(t: float) -> float | None:
    return None if math.isinf(t) else t


def _infinite(t: float | None) -> float:
    return math.inf if t is None else float(t)


# -- the model -------------------------------------------------------------------------------------------
@dataclass
class MotionModel:
    """Calibrated timing per robot kind (``pr2``, ``baxter``), straight lines for every other robot."""

    robots: dict[str, RobotTiming] = field(default_factory=dict)
    generic: RobotTiming = field(default_factory=RobotTiming.straight_lines)
    source: str = ""  # where the calibration came from (file and command), for reports

    @classmethod
    def load(cls, path: str | Path | None = None, robot_speed: float = DEFAULT_ROBOT_SPEED,
             grasp_s: float = DEFAULT_GRASP_S) -> MotionModel:
        """The shipped calibration (or ``path``); robots it does not cover move at ``robot_speed``."""
        path = Path(path) if path is not None else default_model_path()
        try:
            data = json.loads(path.read_text())
        except OSError as err:
            raise InputError(str(path), "", f"cannot read the motion model ({err.strerror}); "
                                            f"regenerate it with: {CALIBRATE_COMMAND}") from None
        except json.JSONDecodeError as err:
            raise InputError(str(path), "", f"not JSON ({err.msg} at line {err.lineno}); "
                                            f"regenerate it with: {CALIBRATE_COMMAND}") from None
        if not isinstance(data, Mapping) or data.get("format") != MODEL_FORMAT:
            raise InputError(str(path), "format", f"not a motion model ({MODEL_FORMAT}); "
                                                  f"regenerate it with: {CALIBRATE_COMMAND}")
        robots = data.get("robots")
        if not isinstance(robots, Mapping):
            raise InputError(str(path), "robots", "missing: a mapping robot kind -> timing")
        timings = {str(kind): RobotTiming.from_dict(entry, str(path), f"robots.{kind}")
                   for kind, entry in robots.items()}
        return cls(timings, RobotTiming.straight_lines(robot_speed, grasp_s),
                   f"{path} ({data.get('command', CALIBRATE_COMMAND)})")

    def timing_for(self, robot: str) -> RobotTiming:
        model = model_for(robot)
        return self.robots.get(model.name, self.generic) if model is not None else self.generic

    def calibrated(self, robot: str) -> bool:
        model = model_for(robot)
        return model is not None and model.name in self.robots

    def plan(self, robot: str, base: Point, start: Point, obj: str, position: Point, place: Point, home: Point,
             now: float) -> MotionPlan:
        """The PickAndPlace of ``obj`` (at ``position``) to ``place`` by ``robot``, starting at ``now``."""
        timing = self.timing_for(robot)
        right = right_of(base) if timing.pause_right_m else (0.0, 0.0, 0.0)
        pause = (place[0] + timing.pause_right_m * right[0], place[1] + timing.pause_right_m * right[1], place[2])
        grasp = (position[0], position[1], position[2] + timing.grasp_above_m)
        lifted = (grasp[0], grasp[1], grasp[2] + timing.lift_m)
        release = (place[0], place[1], place[2] + timing.grasp_above_m)
        above_place = (release[0], release[1], release[2] + timing.lift_m)
        legs = [("approach", start, grasp, math.dist(start, position)),
                ("grasp", grasp, grasp, 0.0),
                ("lift", grasp, lifted, 0.0),
                ("carry", lifted, above_place, math.dist(position, pause)),
                ("place", above_place, release, 0.0),
                ("retreat", release, home, math.dist(place, home))]
        spans, t = [], now
        for phase, origin, target, distance in legs:
            duration = timing.phases[phase].duration(distance)
            spans.append(PhaseSpan(phase, t, t + duration, origin, target))
            t += duration
        by_phase = {s.phase: s for s in spans}
        return MotionPlan(robot, obj, place, tuple(spans), grasped_at=by_phase["grasp"].end,
                          released_at=by_phase["place"].end, grasp_offset=timing.grasp_above_m)

    def duration(self, robot: str, base: Point, start: Point, position: Point, place: Point, home: Point) -> float:
        """How long the PickAndPlace takes (e.g. for planners that compare allocations)."""
        return self.plan(robot, base, start, "", position, place, home, 0.0).end

    def to_dict(self) -> dict:
        return {"robots": {kind: t.to_dict() for kind, t in self.robots.items()},
                "generic": self.generic.to_dict(), "source": self.source}

    @classmethod
    def from_dict(cls, data: Mapping, file: str | None = None) -> MotionModel:
        return cls({str(k): RobotTiming.from_dict(v, file, f"model.robots.{k}") for k, v in data["robots"].items()},
                   RobotTiming.from_dict(data["generic"], file, "model.generic"), str(data.get("source", "")))


MAX_KNOWN_DURATIONS = 4096


class PickAndPlaceSteps:
    """The motion model as a planner's step model: how long a robot's PickAndPlace of a leaf takes from a
    given gripper position, and where it leaves the gripper (home: every motion parks there).

    ``robots``: name -> (base, home); ``objects`` and ``places``: where each object lies and goes.
    """

    def __init__(self, model: MotionModel, robots: Mapping[str, tuple[Point, Point]], objects: Mapping[str, Point],
                 places: Mapping[str, Point]):
        self.model = model
        self.robots = dict(robots)
        self.objects = dict(objects)
        self.places = dict(places)
        # A planner asks for the same few durations thousands of times per plan (every robot from where
        # it is or from home, every open leaf): a phase-by-phase duration costs ten times a lookup.
        self._durations: dict[tuple[str, Point, str], float] = {}

    @classmethod
    def for_scenario(cls, model: MotionModel, scenario) -> PickAndPlaceSteps:
        return cls(model, {r.name: (r.base, r.gripper_start) for r in scenario.robots},
                   {name: o.position for name, o in scenario.objects.items()},
                   {name: o.place for name, o in scenario.objects.items()})

    def duration(self, robot: str, position: Point, leaf) -> float:
        key = (robot, tuple(position), leaf.obj)
        known = self._durations.get(key)
        if known is not None:
            return known
        if len(self._durations) >= MAX_KNOWN_DURATIONS:  # positions of cut motions vary: stay bounded
            self._durations.clear()
        base, home = self.robots[robot]
        value = self._durations[key] = self.model.duration(robot, base, position, self.objects[leaf.obj],
                                                           self.places[leaf.obj], home)
        return value

    def end_position(self, robot: str, leaf) -> Point:
        return self.robots[robot][1]
