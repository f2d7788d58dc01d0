"""The vision node: the head camera and the detection pipeline over ROS (a thin adapter).

Two ways to run it:

(a) inside the sim node's process (the fast way: no image copies between processes). The sim node,
    after ``rospy.init_node``, calls::

        from multi_robot_task_tree.ros.vision_node import attach_vision
        from multi_robot_task_tree.vision.frames import world_render_fn
        vision = attach_vision(world_render_fn(world), rate=1.0)   # ~vision_model, ~vision_save params
        ...
        vision.shutdown()

(b) as its own node, ``rosrun multi_robot_task_tree vision_node``, with a frame source:
    ``--scenario FILE`` builds its own pybullet world from a scenario (static: when no sim node runs),
    ``--from-topics`` reads the camera topics below that another node publishes (no self-filter then).

Services (names relative to the node's namespace: /vision/... in the root namespace):
    /vision/get_object_pose   multi_robot_task_tree/GetObjectPose  (object_name -> found, pose, confidence, reason)
    /vision/list_objects      multi_robot_task_tree/ListObjects    (every known object in view)
Topics (published on every look, ``~rate`` looks per second, and on demand by the services):
    /vision/detections                   sensor_msgs/Image rgb8, annotated: regions, labels, confidences
    /vision/object_poses                 multi_robot_task_tree/ObjectPoses (world frame)
    /pr2/head_camera/rgb/image_raw       sensor_msgs/Image rgb8
    /pr2/head_camera/depth/image_raw     sensor_msgs/Image 32FC1, metres
    /pr2/head_camera/rgb/camera_info     sensor_msgs/CameraInfo
    /pr2/head_camera/pose                geometry_msgs/PoseStamped: the optical frame in "world"
Parameters (private; command-line options override them): ~model, ~rate (Hz, default 1), ~max_age (s,
default 0.5), ~save (directory for annotated PNGs), ~scenario, ~from_topics, ~robot (default pr2).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
from pathlib import Path

import cv2
import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo, Image

from ..errors import InputError
from ..msg import Detection as DetectionMsg
from ..msg import ObjectPoses
from ..sim.camera import CameraIntrinsics
from ..srv import GetObjectPose, GetObjectPoseResponse, ListObjects, ListObjectsResponse
from ..vision.frames import Frame, RenderFn
from ..vision.model_file import default_model_path
from ..vision.pipeline import Detection, FrameResult, annotate
from ..vision.service import VisionService
from .cli import init_node, start_node
from .conversions import to_pose

FRAME = "world"
OPTICAL_FRAME = "head_camera_optical"



def image_msg(array: np.ndarray, encoding: str, stamp, frame_id: str) -> Image:
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = array.shape[:2]
    msg.encoding = encoding
    msg.is_bigendian = 0
    data = np.ascontiguousarray(array)
    msg.step = int(data.strides[0])
    msg.data = data.tobytes()
    return msg


def camera_info_msg(k: CameraIntrinsics, stamp) -> CameraInfo:
    msg = CameraInfo()
    msg.header.stamp = stamp
    msg.header.frame_id = OPTICAL_FRAME
    msg.width, msg.height = k.width, k.height
    msg.distortion_model = "plumb_bob"
    msg.D = [0.0] * 5
    msg.K = [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]
    msg.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.P = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def pose_stamped(position, orientation, stamp) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME
    msg.pose = to_pose(position, orientation)
    return msg


class VisionNode:
    """ROS wiring around a :class:`VisionService`: the two services, the topics, the look loop."""

    def __init__(self, service: VisionService, rate: float = 1.0, save_dir: str | None = None,
                 camera_ns: str = "/pr2/head_camera", publish_camera: bool = True):
        self.service = service
        self.rate = rate
        self.save_dir = Path(save_dir) if save_dir else None
        if self.save_dir is not None:
            self.save_dir.mkdir(parents=True, exist_ok=True)
        self._saved = 0
        # relative names: /vision/... in the root namespace, where the sim node runs; a second vision node
        # (e.g. one fed by topics) can run beside it in a namespace of its own
        self.detections_pub = rospy.Publisher("vision/detections", Image, queue_size=1)
        self.poses_pub = rospy.Publisher("vision/object_poses", ObjectPoses, queue_size=10)
        self.publish_camera = publish_camera
        if publish_camera:
            self.rgb_pub = rospy.Publisher(f"{camera_ns}/rgb/image_raw", Image, queue_size=1)
            self.depth_pub = rospy.Publisher(f"{camera_ns}/depth/image_raw", Image, queue_size=1)
            self.info_pub = rospy.Publisher(f"{camera_ns}/rgb/camera_info", CameraInfo, queue_size=1)
            self.camera_pose_pub = rospy.Publisher(f"{camera_ns}/pose", PoseStamped, queue_size=1)
        service.add_listener(self.publish)
        self.get_pose_srv = rospy.Service("vision/get_object_pose", GetObjectPose, self.handle_get_object_pose)
        self.list_srv = rospy.Service("vision/list_objects", ListObjects, self.handle_list_objects)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="vision_looks", daemon=True)
        if rate > 0:
            self._thread.start()

    # -- services ------------------------------------------------------------------------------------
    def handle_get_object_pose(self, request) -> GetObjectPoseResponse:
        answer = self.service.get_object_pose(request.object_name)
        response = GetObjectPoseResponse(found=answer.found, confidence=answer.confidence, reason=answer.reason)
        response.pose.header.stamp = rospy.Time.now()
        response.pose.header.frame_id = FRAME
        if answer.found:
            response.pose.pose = to_pose(answer.position, answer.orientation)
        else:
            response.pose.pose.orientation.w = 1.0
        return response

    def handle_list_objects(self, request) -> ListObjectsResponse:
        stamp = rospy.Time.now()
        return ListObjectsResponse(detections=[self.detection_msg(d, stamp) for d in self.service.list_objects()])

    @staticmethod
    def detection_msg(det: Detection, stamp) -> DetectionMsg:
        return DetectionMsg(name=det.label, pose=pose_stamped(det.position, det.orientation, stamp),
                            confidence=det.confidence)

    # -- topics --------------------------------------------------------------------------------------
    def publish(self, result: FrameResult) -> None:
        if rospy.is_shutdown():
            return
        stamp = rospy.Time.now()
        frame = result.frame
        known = {}
        for det in result.detections:
            if det.known and (det.label not in known or det.confidence > known[det.label].confidence):
                known[det.label] = det
        poses = ObjectPoses(names=list(known), poses=[to_pose(d.position, d.orientation) for d in known.values()])
        poses.header.stamp, poses.header.frame_id = stamp, FRAME
        self.poses_pub.publish(poses)
        annotated = annotate(result)
        self.detections_pub.publish(image_msg(annotated, "rgb8", stamp, OPTICAL_FRAME))
        if self.publish_camera:
            self.rgb_pub.publish(image_msg(frame.rgb, "rgb8", stamp, OPTICAL_FRAME))
            self.depth_pub.publish(image_msg(frame.depth.astype("<f4"), "32FC1", stamp, OPTICAL_FRAME))
            self.info_pub.publish(camera_info_msg(frame.intrinsics, stamp))
            self.camera_pose_pub.publish(pose_stamped(frame.optical_pose[0], frame.optical_pose[1], stamp))
        if self.save_dir is not None:
            path = self.save_dir / f"detections_{self._saved:05d}.png"
            cv2.imwrite(str(path), cv2.cvtColor(annotated, cv2.COLOR_RGB2BGR))
            self._saved += 1

    def _loop(self) -> None:
        """Look every ``1 / rate`` seconds, counting the looks that queries made: a render holds the sim's
        world lock for a few hundred milliseconds, so the camera never runs faster than it must."""
        period = 1.0 / self.rate
        while not self._stop.is_set() and not rospy.is_shutdown():
            if self.service.seconds_since_look() >= period:
                try:
                    self.service.look()
                except Exception as err:  # noqa: BLE001 - keep looking; the services report the failure
                    rospy.logwarn_throttle(10.0, f"vision: look failed: {type(err).__name__}: {err}")
            self._stop.wait(max(0.02, period - self.service.seconds_since_look()))

    def shutdown(self) -> None:
        self._stop.set()
        self.get_pose_srv.shutdown()
        self.list_srv.shutdown()
        if self._thread.is_alive():
            self._thread.join(5.0)


def attach_vision(render_fn: RenderFn, model_path: str | None = None, rate: float | None = None,
                  save_dir: str | None = None, max_age: float | None = None,
                  camera_ns: str = "/pr2/head_camera") -> VisionNode:
    """Serve vision from a render function in this (already initialised) ROS node.

    Unset arguments come from the private parameters ``~vision_model``, ``~vision_rate``,
    ``~vision_save`` and ``~vision_max_age``. A bad model file raises :class:`InputError`.
    """
    model_path = model_path or rospy.get_param("~vision_model", "") or None
    rate = float(rospy.get_param("~vision_rate", 1.0)) if rate is None else rate
    save_dir = save_dir or rospy.get_param("~vision_save", "") or None
    max_age = float(rospy.get_param("~vision_max_age", 0.5)) if max_age is None else max_age
    service = VisionService(render_fn, model_path, max_age=max_age)
    node = VisionNode(service, rate, save_dir, camera_ns)
    rospy.loginfo(f"vision: serving /vision/get_object_pose for {', '.join(service.objects)} "
                  f"(model {service.model.file}), {rate:g} looks/s")
    return node


class TopicFrames:
    """Frames from the camera topics of another node (rgb, depth, camera_info, pose): the latest of each."""

    def __init__(self, camera_ns: str = "/pr2/head_camera"):
        self._lock = threading.Lock()
        self._latest: dict[str, object] = {}
        self._subs = [
            rospy.Subscriber(f"{camera_ns}/rgb/image_raw", Image, self._keep, "rgb", queue_size=1),
            rospy.Subscriber(f"{camera_ns}/depth/image_raw", Image, self._keep, "depth", queue_size=1),
            rospy.Subscriber(f"{camera_ns}/rgb/camera_info", CameraInfo, self._keep, "info", queue_size=1),
            rospy.Subscriber(f"{camera_ns}/pose", PoseStamped, self._keep, "pose", queue_size=1),
        ]
        self.camera_ns = camera_ns

    def _keep(self, msg, key: str) -> None:
        with self._lock:
            self._latest[key] = msg

    def __call__(self) -> Frame:
        with self._lock:
            latest = dict(self._latest)
        missing = [k for k in ("rgb", "depth", "info", "pose") if k not in latest]
        if missing:
            raise RuntimeError(f"no {', '.join(missing)} message on {self.camera_ns} yet")
        rgb_msg, depth_msg, info, pose_msg = latest["rgb"], latest["depth"], latest["info"], latest["pose"]
        if rgb_msg.encoding != "rgb8" or depth_msg.encoding != "32FC1":
            raise RuntimeError(f"need rgb8 and 32FC1 images, got {rgb_msg.encoding} and {depth_msg.encoding}")
        rgb = np.frombuffer(rgb_msg.data, np.uint8).reshape(rgb_msg.height, rgb_msg.step)[:, :rgb_msg.width * 3]
        rgb = rgb.reshape(rgb_msg.height, rgb_msg.width, 3)
        depth = np.frombuffer(depth_msg.data, "<f4").reshape(depth_msg.height, depth_msg.step // 4)
        depth = depth[:, :depth_msg.width].astype(np.float32)
        k = CameraIntrinsics(info.width, info.height, info.K[0], info.K[4], info.K[2], info.K[5])
        p, q = pose_msg.pose.position, pose_msg.pose.orientation
        return Frame(rgb, depth, k, ((p.x, p.y, p.z), (q.x, q.y, q.z, q.w)), None, rgb_msg.header.stamp.to_sec())


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vision_node", description="The vision node (see the module docstring).")
    source = ap.add_mutually_exclusive_group()
    source.add_argument("--scenario", help="build an own (static) pybullet world from this scenario file")
    source.add_argument("--from-topics", action="store_true", help="read frames from the camera topics")
    ap.add_argument("--model", help=f"model file (default {default_model_path()})")
    ap.add_argument("--rate", type=float, help="looks per second (default 1; 0: only when asked)")
    ap.add_argument("--max-age", type=float, help="seconds a look answers queries (default 0.5)")
    ap.add_argument("--save", metavar="DIR", help="write each annotated image as a PNG into DIR")
    ap.add_argument("--robot", help="whose head camera (default pr2)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = start_node("vision_node", __doc__, None if argv is None else argv[1:], parser())
    init_node("vision")
    scenario = args.scenario or rospy.get_param("~scenario", "") or None
    from_topics = args.from_topics or bool(rospy.get_param("~from_topics", False))
    robot = args.robot or rospy.get_param("~robot", "pr2")
    world = None
    try:
        if from_topics:
            render_fn: RenderFn = TopicFrames(f"/{robot}/head_camera")
            publish_camera = False
        elif scenario:
            from ..scenario import load_scenario
            from ..sim.world import World
            from ..vision.frames import world_render_fn

            world = World(load_scenario(scenario))
            render_fn = world_render_fn(world, robot)
            publish_camera = True
        else:
            raise InputError(None, "~scenario", "give a frame source: --scenario FILE (an own world) or "
                                                "--from-topics (another node's camera topics); inside the sim "
                                                "node use attach_vision()")
        model = args.model or rospy.get_param("~model", "") or None
        rate = args.rate if args.rate is not None else float(rospy.get_param("~rate", 1.0))
        max_age = args.max_age if args.max_age is not None else float(rospy.get_param("~max_age", 0.5))
        save = args.save or rospy.get_param("~save", "") or None
        service = VisionService(render_fn, model, max_age=max_age)
        node = VisionNode(service, rate, save, f"/{robot}/head_camera", publish_camera)
    except InputError as err:
        print(f"vision_node: error: {err}", file=sys.stderr)
        if world is not None:
            world.close()
        return 2
    rospy.loginfo(f"vision: ready, {', '.join(service.objects)} (model {service.model.file}); "
                  f"source {'topics' if from_topics else scenario}; pid {os.getpid()}")
    rospy.spin()
    node.shutdown()
    if world is not None:
        world.close()
    return 0
