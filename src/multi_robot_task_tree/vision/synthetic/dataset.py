"""Labelled scenes rendered from the sim, for training and for held-out evaluation.

A :class:`Studio` is a sim :class:`~multi_robot_task_tree.sim.world.World` (table, PR2, Baxter) with one
body of each of the seven objects spawned by ``sim.objects.spawn_object``; a :class:`SceneLayout` puts
some of them on the table (random position and yaw, upright), parks the others out of sight under the
floor, adds *distractors* (spheres, boxes and cylinders of colours unlike any known object's, which
the classifier must call "unknown" rather than the nearest known object), moves the robots' arms,
and renders the PR2's head camera under random lighting. The renderer's
segmentation is the ground truth that names each region (training labels, evaluation scores); the
pipeline itself never reads it.

Layouts are drawn from ``numpy.random.default_rng([seed, stream, index])``: the same seed gives the
same scenes on any number of worker processes, and the evaluation's stream never repeats a training
layout.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from multi_robot_task_tree.camera import world_to_pixels
from multi_robot_task_tree.geometry import Point, Pose
from multi_robot_task_tree.objects import OBJECT_NAMES, OBJECTS
from multi_robot_task_tree.sim.camera import HeadCamera
from multi_robot_task_tree.sim.geometry import top_down_quat
from multi_robot_task_tree.sim.objects import spawn_object
from multi_robot_task_tree.sim.table import TABLE_COLOUR
from multi_robot_task_tree.sim.world import World
from multi_robot_task_tree.table import TABLE
from multi_robot_task_tree.vision.background import DepthBackground
from multi_robot_task_tree.vision.classifier import UNKNOWN
from multi_robot_task_tree.vision.empty_table import learn_empty_table
from multi_robot_task_tree.vision.frames import Frame
from multi_robot_task_tree.vision.regions import Region
from multi_robot_task_tree.vision.synthetic.rendering import (
    DEFAULT_LIGHTING,
    Lighting,
    frame_from_camera,
    render,
)
from multi_robot_task_tree.vision.table import TableTop

TRAIN_STREAM = 1
EVAL_STREAM = 2
PR2_BASE_YS = (0.0, -0.25, 0.25)  # where the scenarios put a PR2 (team_4 has two, at -/+0.25)
PR2_HOME = (-0.45, -0.15, 0.85)
BAXTER_HOME = (0.45, 0.15, 0.85)
PARK_Z = -1.0  # under the floor: out of sight
PLACE_MARGIN = 0.06  # m inside the table edge
IMAGE_MARGIN = 12  # px: an object's centre this far inside the image at least
PURE = 0.85  # share of a region's pixels on one object for it to be labelled that object
MIXED = 0.6  # below this share the region is a merge of several things: labelled unknown
VISIBLE_PIXELS = 100  # an object with fewer pixels in view is not expected to be found


@dataclass(frozen=True)
class PlacedObject:
    name: str
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Distractor:
    """A thing on the table that is none of the known objects."""

    geom: str  # "sphere" (size: radius), "box" (half extents x, y, z), "cylinder" (radius, height)
    size: tuple[float, ...]
    colour: tuple[float, float, float]
    x: float
    y: float
    yaw: float

    @property
    def half_height(self) -> float:
        if self.geom == "sphere":
            return self.size[0]
        if self.geom == "box":
            return self.size[2]
        return self.size[1] / 2

    @property
    def footprint_radius(self) -> float:
        if self.geom == "box":
            return math.hypot(self.size[0], self.size[1])
        return self.size[0]


DISTRACTOR_COLOUR_DISTANCE = 0.3  # RGB distance (0..1 per channel) from every known object's colour
TABLE_RGB = TABLE_COLOUR[:3]


def distractor_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """A colour far from every known object's (and from the table's grey): novel by colour."""
    known = [shape.colour[:3] for shape in OBJECTS.values()] + [TABLE_RGB]
    while True:
        colour = tuple(float(c) for c in rng.uniform(0.05, 1.0, 3))
        if min(math.dist(colour, k) for k in known) >= DISTRACTOR_COLOUR_DISTANCE:
            return colour  # type: ignore[return-value]


def random_distractor(rng: np.random.Generator, x: float, y: float) -> Distractor:
    geom = ("sphere", "box", "cylinder")[int(rng.integers(3))]
    if geom == "sphere":
        size: tuple[float, ...] = (float(rng.uniform(0.02, 0.04)),)
    elif geom == "box":
        size = tuple(float(v) for v in rng.uniform((0.01, 0.01, 0.008), (0.045, 0.045, 0.045)))
    else:
        size = (float(rng.uniform(0.015, 0.04)), float(rng.uniform(0.02, 0.1)))
    return Distractor(geom, size, distractor_colour(rng), x, y, float(rng.uniform(-math.pi, math.pi)))


@dataclass
class SceneLayout:
    objects: list[PlacedObject]
    lighting: Lighting = DEFAULT_LIGHTING
    pr2_base_y: float = 0.0
    pr2_gripper: Point | None = None  # None: its home pose
    baxter_gripper: Point | None = None
    self_filter: bool = True
    distractors: list[Distractor] = field(default_factory=list)


def footprint_radius(name: str) -> float:
    x, y, _ = OBJECTS[name].size
    return math.hypot(x, y) / 2


def _visible(camera_pose: Pose, camera: HeadCamera, x: float, y: float, z: float) -> bool:
    u, v = world_to_pixels(np.array([[x, y, z]]), camera.intrinsics, camera_pose)[0]
    return IMAGE_MARGIN <= u < camera.width - IMAGE_MARGIN and IMAGE_MARGIN <= v < camera.height - IMAGE_MARGIN


def random_layout(rng: np.random.Generator, optical_poses: dict[float, Pose], camera: HeadCamera,
                  alone_share: float = 0.3, distractor_share: float = 0.4) -> SceneLayout:
    """A random scene: one object alone, or 2 to 7 in clutter, sometimes with one or two distractors;
    random lighting, arms and camera position."""
    base_y = float(PR2_BASE_YS[int(rng.integers(len(PR2_BASE_YS)))])
    pose = optical_poses[base_y]
    alone = rng.random() < alone_share
    count = 1 if alone else int(rng.integers(2, len(OBJECT_NAMES) + 1))
    names = [str(n) for n in rng.permutation(OBJECT_NAMES)[:count]]
    half_x, half_y = TABLE.length_x / 2 - PLACE_MARGIN, TABLE.width_y / 2 - PLACE_MARGIN
    if alone:
        area = (-half_x, half_x, -half_y, half_y)
    else:  # a patch of the table, so that neighbours come close (as in the scenarios: 1 cm gaps)
        w, h = rng.uniform(0.25, 0.5), rng.uniform(0.3, 0.6)
        cx, cy = rng.uniform(-half_x + w / 2, half_x - w / 2), rng.uniform(-half_y + h / 2, half_y - h / 2)
        area = (cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2)
    extras = int(rng.integers(1, 3)) if rng.random() < distractor_share else 0
    placed: list[PlacedObject] = []
    distractors: list[Distractor] = []
    occupied: list[tuple[float, float, float]] = []  # x, y, footprint radius
    for item in [*names, *([None] * extras)]:
        for _ in range(200):
            x, y = float(rng.uniform(area[0], area[1])), float(rng.uniform(area[2], area[3]))
            candidate = random_distractor(rng, x, y) if item is None else None
            radius = candidate.footprint_radius if candidate is not None else footprint_radius(item)
            gap = rng.uniform(0.005, 0.04)
            if any(math.hypot(x - ox, y - oy) < radius + r + gap for ox, oy, r in occupied):
                continue
            if not _visible(pose, camera, x, y, 0.64):
                continue
            occupied.append((x, y, radius))
            if candidate is not None:
                distractors.append(candidate)
            else:
                placed.append(PlacedObject(item, x, y, float(rng.uniform(-math.pi, math.pi))))
            break
    lighting = DEFAULT_LIGHTING if rng.random() < 0.2 else Lighting.random(rng)
    pr2_gripper = None
    if rng.random() < 0.5:  # the arm somewhere over the near half of the table, occluding now and then
        pr2_gripper = (float(rng.uniform(-0.45, -0.05)), float(base_y + rng.uniform(-0.4, 0.3)),
                       float(rng.uniform(0.70, 0.95)))
    baxter_gripper = None
    if rng.random() < 0.3:
        baxter_gripper = (float(rng.uniform(0.1, 0.45)), float(rng.uniform(-0.3, 0.4)), float(rng.uniform(0.70, 0.95)))
    return SceneLayout(placed, lighting, base_y, pr2_gripper, baxter_gripper, self_filter=rng.random() < 0.85,
                       distractors=distractors)


@dataclass
class RenderedScene:
    """A rendered layout with its ground truth."""

    layout: SceneLayout
    frame: Frame
    segmentation: np.ndarray
    bodies: dict[int, str]  # body id -> object name (objects only)
    truth: dict[str, tuple[Point, float]]  # object -> (centre, yaw)

    def visible_objects(self) -> dict[str, int]:
        """Objects on view with at least :data:`VISIBLE_PIXELS` pixels (not hidden by others or by arms)."""
        counts = Counter(self.segmentation.ravel().tolist())
        return {name: counts[body] for body, name in self.bodies.items()
                if name in self.truth and counts[body] >= VISIBLE_PIXELS}

    def region_truth(self, region: Region) -> tuple[str | None, float]:
        """The object a region shows (or :data:`UNKNOWN` for robot parts and merges; None: ambiguous)."""
        ids, counts = np.unique(self.segmentation[region.rows, region.cols], return_counts=True)
        best = int(np.argmax(counts))
        share = counts[best] / region.area
        name = self.bodies.get(int(ids[best]))
        if name is not None and share >= PURE:
            return name, float(share)
        if name is None or share < MIXED:
            return UNKNOWN, float(share)
        return None, float(share)


def spawn_distractor(client: int, d: Distractor) -> int:
    """A static body for a distractor, resting on the table."""
    if d.geom == "sphere":
        visual = p.createVisualShape(p.GEOM_SPHERE, radius=d.size[0], rgbaColor=(*d.colour, 1.0), physicsClientId=client)
    elif d.geom == "box":
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=list(d.size), rgbaColor=(*d.colour, 1.0),
                                     physicsClientId=client)
    else:
        visual = p.createVisualShape(p.GEOM_CYLINDER, radius=d.size[0], length=d.size[1], rgbaColor=(*d.colour, 1.0),
                                     physicsClientId=client)
    return p.createMultiBody(0.0, -1, visual, (d.x, d.y, TABLE.top_z + d.half_height),
                             p.getQuaternionFromEuler((0.0, 0.0, d.yaw)), physicsClientId=client)


@dataclass
class _Rig:
    world: World
    bodies: dict[str, int]
    robot_bodies: list[int]
    optical_pose: Pose
    background: DepthBackground


@dataclass
class Studio:
    """Worlds to render layouts in, one per PR2 base position, each with its learned depth background."""

    camera: HeadCamera = field(default_factory=HeadCamera)
    _rigs: dict[float, _Rig] = field(default_factory=dict)

    def rig(self, base_y: float) -> _Rig:
        if base_y not in self._rigs:
            scenario = {
                "name": "vision_studio", "file": None,
                "robots": [{"name": "pr2", "base": [-0.75, base_y, 0.0],
                            "gripper_start": [PR2_HOME[0], PR2_HOME[1] + base_y, PR2_HOME[2]]},
                           {"name": "baxter", "base": [0.75, 0.0, 0.0], "gripper_start": list(BAXTER_HOME)}],
                "objects": {},
            }
            world = World(scenario)
            bodies = {name: spawn_object(world.client, name, (0.0, 0.0, PARK_Z)) for name in OBJECT_NAMES}
            robot_bodies = [b for b, n in world.body_names().items() if n in world.robot_names]
            cam_frame = world.render_head_camera(self.camera)
            optical = cam_frame.optical_pose
            background = learn_empty_table(TableTop.of(world.table), self.camera.intrinsics, optical)
            self._rigs[base_y] = _Rig(world, bodies, robot_bodies, optical, background)
        return self._rigs[base_y]

    def optical_poses(self) -> dict[float, Pose]:
        return {y: self.rig(y).optical_pose for y in PR2_BASE_YS}

    def _reach(self, world: World, robot: str, target: Point | None, home: Point) -> None:
        goal = target if target is not None else home
        arm = world.arm(robot)
        yaw = world.natural_grasp_yaw(robot, goal)
        arm.reset(arm.ik.solve(goal, top_down_quat(yaw)).q)

    def render(self, layout: SceneLayout) -> RenderedScene:
        rig = self.rig(layout.pr2_base_y)
        world, client = rig.world, rig.world.client
        on_table = {o.name: o for o in layout.objects}
        truth = {}
        for name, body in rig.bodies.items():
            if name in on_table:
                o = on_table[name]
                centre = (o.x, o.y, World.rest_height(name))
                p.resetBasePositionAndOrientation(body, centre, p.getQuaternionFromEuler((0, 0, o.yaw)),
                                                  physicsClientId=client)
                truth[name] = (centre, o.yaw)
            else:
                p.resetBasePositionAndOrientation(body, (0.0, 0.0, PARK_Z), (0, 0, 0, 1), physicsClientId=client)
        self._reach(world, "pr2", layout.pr2_gripper, (PR2_HOME[0], PR2_HOME[1] + layout.pr2_base_y, PR2_HOME[2]))
        self._reach(world, "baxter", layout.baxter_gripper, BAXTER_HOME)
        extra = [spawn_distractor(client, d) for d in layout.distractors]
        try:
            cam = render(self.camera, client, world.camera_link_pose("pr2"), layout.lighting)
        finally:
            for body in extra:
                p.removeBody(body, physicsClientId=client)
        frame = frame_from_camera(cam, rig.robot_bodies if layout.self_filter else (), table=world.table)
        bodies = {body: name for name, body in rig.bodies.items()}
        return RenderedScene(layout, frame, cam.segmentation, bodies, truth)

    def background(self, base_y: float) -> DepthBackground:
        return self.rig(base_y).background

    def close(self) -> None:
        for rig in self._rigs.values():
            rig.world.close()
        self._rigs.clear()
