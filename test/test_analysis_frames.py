"""analyze_bag --frames (analysis/frames.py): a real head-camera render in a bag with its CameraInfo and
TF, annotated from the bag alone; the camera pose composed from the bag's TF is the sim's; each object
is marked where it is in the image, with its step's state."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from synthetic_bags import START_STAMP, scripted_events, scripted_states, write_bag

from multi_robot_task_tree.analysis import msgtypes
from multi_robot_task_tree.analysis.bag import read_bag
from multi_robot_task_tree.analysis.frames import Transforms, write_frames
from multi_robot_task_tree.analysis.timeline import Execution
from multi_robot_task_tree.camera import world_to_pixels
from multi_robot_task_tree.geometry import compose, invert
from multi_robot_task_tree.scenario import load_scenario
from multi_robot_task_tree.sim.world import World
from multi_robot_task_tree.tree.loader import load_task

pytestmark = pytest.mark.slow  # a pybullet render

ROOT = Path(__file__).resolve().parents[1]
OPTICAL = "pr2/head_camera_optical_frame"


def _time(store, seconds):
    sec = math.floor(seconds)
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((seconds - sec) * 1e9)))


def _header(store, seconds, frame):
    return store.types["std_msgs/msg/Header"](seq=0, stamp=_time(store, seconds), frame_id=frame)


def _transform(store, seconds, parent, child, pose):
    t = store.types
    (x, y, z), (qx, qy, qz, qw) = pose
    return t["geometry_msgs/msg/TransformStamped"](
        header=_header(store, seconds, parent), child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](translation=t["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                                                   rotation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))


@pytest.fixture(scope="module")
def camera_bag(tmp_path_factory):
    """tea_time_1 seen by the PR2's head camera at t = 1 s, while the PR2 runs the Cup's step."""
    scenario = load_scenario(str(ROOT / "config/scenarios/tea_time_1.yaml"))
    with World(scenario) as world:
        frame = world.render_head_camera(segmentation=False)
        base = (world.base_pose("pr2")[0], (0.0, 0.0, math.sin(world.base_pose("pr2")[1] / 2),
                                            math.cos(world.base_pose("pr2")[1] / 2)))
        objects = {name: pose[0] for name, pose in world.object_poses().items()}
    optical = frame.optical_pose
    store = msgtypes.typestore()
    types, k, t = store.types, frame.intrinsics, 1.0
    image = types["sensor_msgs/msg/Image"](header=_header(store, START_STAMP + t, OPTICAL), height=k.height,
                                           width=k.width, encoding="rgb8", is_bigendian=0, step=k.width * 3,
                                           data=np.ascontiguousarray(frame.rgb).reshape(-1))
    info = types["sensor_msgs/msg/CameraInfo"](
        header=_header(store, START_STAMP + t, OPTICAL), height=k.height, width=k.width, distortion_model="plumb_bob",
        D=np.zeros(5), K=np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1.0]), R=np.eye(3).reshape(-1),
        P=np.array([k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1.0, 0]), binning_x=0, binning_y=0,
        roi=types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
    # TF as the sim and robot_state_publisher give it: world -> base (static), base -> optical (static here)
    static = types["tf2_msgs/msg/TFMessage"](transforms=[
        _transform(store, START_STAMP, "world", "pr2/base_link", base),
        _transform(store, START_STAMP, "pr2/base_link", OPTICAL, compose(invert(base), optical)),
    ])
    tree = load_task(str(ROOT / "config/tasks/tea_time.yaml"))
    script = [Execution("pr2", "PickAndPlace(Cup)", "Cup", 0.5, 3.0)]
    path = tmp_path_factory.mktemp("frames") / "camera.bag"
    write_bag(path, scripted_states(tree, script, ["pr2", "baxter"], rate_hz=10.0),
              object_poses={"sim": [(0.0, objects)]}, events=scripted_events(tree, script, ["pr2", "baxter"]),
              messages=[(0.0, "/tf_static", "tf2_msgs/msg/TFMessage", static),
                        (t, "/pr2/head_camera/rgb/image_raw", "sensor_msgs/msg/Image", image),
                        (t, "/pr2/head_camera/rgb/camera_info", "sensor_msgs/msg/CameraInfo", info)])
    return path, frame, objects


def test_the_bags_tf_composes_to_the_cameras_pose(camera_bag):
    path, frame, _ = camera_bag
    from multi_robot_task_tree.analysis.bagfile import open_bag

    bag = open_bag(path, only_types=("tf2_msgs/msg/TFMessage",))
    tf = Transforms()
    for raw in bag.iter_topic("/tf_static"):
        tf.add(bag.deserialize(raw).transforms, static=True)
    (x, y, z), q = tf.lookup("world", OPTICAL, START_STAMP + 1.0)
    assert (x, y, z) == pytest.approx(frame.optical_pose[0], abs=1e-6)
    assert abs(sum(a * b for a, b in zip(q, frame.optical_pose[1], strict=True))) == pytest.approx(1.0, abs=1e-6)
    assert tf.lookup("world", "nowhere", 0.0) is None


def test_each_object_is_marked_on_its_pixels_with_its_steps_state(camera_bag, tmp_path):
    path, frame, objects = camera_bag
    run = read_bag(path)
    written = write_frames(run, tmp_path, step=0.0)
    assert len(written) == 1 and written[0].name == "camera_frame_00001.00.png"
    drawn = cv2.cvtColor(cv2.imread(str(written[0])), cv2.COLOR_BGR2RGB)
    assert drawn.shape == frame.rgb.shape
    changed = np.any(drawn != frame.rgb, axis=2)
    pixels = world_to_pixels(np.array(list(objects.values())), frame.intrinsics, frame.optical_pose)
    for name, (u, v) in zip(objects, pixels, strict=True):
        ring = changed[int(v) - 6:int(v) + 7, int(u) - 6:int(u) + 7]
        assert ring.any(), name  # the marker is drawn where the object is seen
    # the Cup's step runs on the PR2 at t = 1 s: its marker is drawn in the running colour (light green)
    u, v = (int(round(c)) for c in pixels[list(objects).index("Cup")])
    patch = drawn[v - 6:v + 7, u - 6:u + 7].reshape(-1, 3).astype(int)
    assert any(g > 180 and g - r > 40 and g - b > 40 for r, g, b in patch)


def test_a_bag_without_images_says_so(tmp_path):
    tree = load_task(str(ROOT / "config/tasks/tea_time.yaml"))
    script = [Execution("pr2", "PickAndPlace(Cup)", "Cup", 0.5, 3.0)]
    path = write_bag(tmp_path / "plain.bag", scripted_states(tree, script, ["pr2"], rate_hz=10.0))
    out = subprocess.run([sys.executable, str(ROOT / "scripts/analyze_bag"), str(path), "--no-plots", "--frames",
                          str(tmp_path / "f")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "no camera images in this bag" in out.stderr and "record_images:=true" in out.stderr
    assert "Traceback" not in out.stderr
