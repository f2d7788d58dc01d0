"""The vision node: the detection pipeline over a camera's ROS topics and TF (a thin adapter).

It reads a camera as a Kinect driver publishes it, and knows nothing of the simulator:
    <camera>/rgb/image_raw       sensor_msgs/Image rgb8
    <camera>/depth/image_raw     sensor_msgs/Image 32FC1, metres along the optical axis, registered to rgb
    <camera>/rgb/camera_info     sensor_msgs/CameraInfo
all three with one stamp and the optical frame as frame_id. From TF, at the image's stamp: the optical
frame's pose in the world, the table's pose, and every link of the robots whose bodies the self-filter
keeps out of the regions (shapes from their /<robot>/robot_description, frames <robot>/<link>).
Each new frame is processed once, as it arrives (the camera sets the pace).

Services (names relative to the node's namespace: /vision/... in the root namespace):
    vision/get_object_pose   multi_robot_task_tree/GetObjectPose  (object_name -> found, pose, confidence, reason)
    vision/list_objects      multi_robot_task_tree/ListObjects    (every known object in view)
Topics (published for every processed frame, stamped with the image's time):
    vision/detections        sensor_msgs/Image rgb8, annotated: regions, labels, confidences
    vision/object_poses      multi_robot_task_tree/ObjectPoses (world frame)
Parameters (private; command-line options override them):
    ~camera        camera namespace                                        default /pr2/head_camera
    ~world_frame   the frame poses are given in                            default world
    ~table_frame   TF frame of the table top's centre, z up                default table
    ~table_size    [x, y] extent of the table top (m)                      default [0.9, 1.2], the sim's table
    ~robots        robots to filter out, comma-separated   default: every /<robot>/robot_description there is
    ~self_filter_padding   m added around each robot shape                 default 0.01
    ~model, ~max_age (s a result answers queries, default 0.5), ~save (directory for annotated PNGs),
    ~tf_timeout (wall s to wait for a frame's transforms, default 1.0)
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
from pathlib import Path

import cv2
import message_filters
import rospy
import tf2_ros
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo, Image

from ..camera import CameraIntrinsics
from ..errors import InputError
from ..geometry import Pose
from ..msg import Detection as DetectionMsg
from ..msg import ObjectPoses
from ..srv import GetObjectPose, GetObjectPoseResponse, ListObjects, ListObjectsResponse
from ..table import TABLE
from ..vision.frames import Frame
from ..vision.model_file import default_model_path
from ..vision.pipeline import Detection, FrameResult, annotate
from ..vision.self_filter import DEFAULT_PADDING_M, SelfFilter, visual_shapes
from ..vision.service import VisionService
from ..vision.table import TableTop
from . import frames
from .cli import init_node, start_node
from .conversions import image_array, image_msg, to_pose, transform_to_tuple


class TopicCamera:
    """The frame source: the latest synchronised rgb, depth and camera_info, posed through TF.

    Calling it returns the newest frame; the same :class:`Frame` object until a newer image arrives
    (the service then reuses its result). Raises RuntimeError with the reason when there is none.
    """

    def __init__(self, camera_ns: str, buffer: tf2_ros.Buffer, table_frame: str, table_size: tuple[float, float],
                 self_filter: SelfFilter | None, world_frame: str = frames.WORLD, tf_timeout: float = 1.0):
        self.camera_ns = camera_ns.rstrip("/")
        self.buffer = buffer
        self.table_frame = table_frame
        self.table_size = table_size
        self.self_filter = self_filter
        self.world_frame = world_frame
        self.tf_timeout = rospy.Duration(tf_timeout)
        self.new_frame = threading.Event()
        self._lock = threading.Lock()
        self._latest: tuple[Image, Image, CameraInfo] | None = None
        self._frame: Frame | None = None
        self._frame_of: tuple | None = None
        self.frame_id = ""  # the optical frame of the latest image
        self.frames = 0
        subs = [message_filters.Subscriber(f"{self.camera_ns}/rgb/image_raw", Image, queue_size=2),
                message_filters.Subscriber(f"{self.camera_ns}/depth/image_raw", Image, queue_size=2),
                message_filters.Subscriber(f"{self.camera_ns}/rgb/camera_info", CameraInfo, queue_size=2)]
        self._sync = message_filters.TimeSynchronizer(subs, queue_size=4)
        self._sync.registerCallback(self._on_images)

    def _on_images(self, rgb: Image, depth: Image, info: CameraInfo) -> None:
        with self._lock:
            self._latest = (rgb, depth, info)
        self.new_frame.set()

    def _lookup(self, frame: str, stamp) -> Pose:
        return transform_to_tuple(self.buffer.lookup_transform(self.world_frame, frame, stamp, self.tf_timeout))

    def __call__(self) -> Frame:
        with self._lock:
            latest = self._latest
        if latest is None:
            raise RuntimeError(f"no frame on {self.camera_ns}/{{rgb,depth}}/image_raw and rgb/camera_info yet")
        if self._frame is not None and self._frame_of is latest:
            return self._frame
        rgb_msg, depth_msg, info = latest
        try:
            rgb = image_array(rgb_msg, f"{self.camera_ns}/rgb/image_raw")
            depth = image_array(depth_msg, f"{self.camera_ns}/depth/image_raw")
        except ValueError as err:
            raise RuntimeError(str(err)) from None
        if rgb.ndim != 3 or depth.ndim != 2 or rgb.shape[:2] != depth.shape or (info.height, info.width) != depth.shape:
            raise RuntimeError(f"rgb {rgb.shape}, depth {depth.shape} and camera_info {info.width}x{info.height} "
                               f"on {self.camera_ns} do not agree (need rgb8 and 32FC1 of one size)")
        stamp = rgb_msg.header.stamp
        self.frame_id = rgb_msg.header.frame_id
        try:
            optical = self._lookup(rgb_msg.header.frame_id, stamp)
            table = TableTop(self._lookup(self.table_frame, rospy.Time(0)), self.table_size)
        except tf2_ros.TransformException as err:
            raise RuntimeError(f"no transform for the camera or the table at {stamp.to_sec():.3f}: {err}") from None
        on_robot = None
        if self.self_filter is not None:
            links: dict[str, Pose] = {}
            for link in self.self_filter.frames:
                try:
                    links[link] = self._lookup(link, stamp)
                except tf2_ros.TransformException as err:
                    rospy.logwarn_throttle(10.0, f"vision: self-filter without {link}: {err}")
            filt = self.self_filter
            on_robot = lambda points: filt(points, links)  # noqa: E731 - the closure holds this frame's poses
        k = CameraIntrinsics(info.width, info.height, info.K[0], info.K[4], info.K[2], info.K[5])
        frame = Frame(rgb, depth, k, optical, table, on_robot=on_robot, stamp=stamp.to_sec())
        self._frame, self._frame_of = frame, latest
        self.frames += 1
        return frame


def robot_self_filter(robots: list[str], padding: float) -> SelfFilter:
    """The robots' visual shapes from their robot_description parameters, under their TF prefixes."""
    shapes = {}
    for robot in robots:
        param = f"/{robot}/robot_description"
        try:
            urdf = rospy.get_param(param)
        except KeyError:
            raise InputError(None, param, f"no robot description for {robot!r}, whose body the self-filter needs "
                                          f"(set ~robots to the robots the camera may see)") from None
        for link, link_shapes in visual_shapes(urdf, file=param).items():
            shapes[frames.robot_frame(robot, link)] = link_shapes
    return SelfFilter(shapes, padding)


def described_robots() -> list[str]:
    """Every robot with a /<robot>/robot_description on the parameter server."""
    return sorted(name.split("/")[1] for name in rospy.get_param_names()
                  if name.count("/") == 2 and name.endswith("/robot_description"))


class VisionNode:
    """ROS wiring around a :class:`VisionService`: the two services, the topics, the processing loop.

    With a :class:`TopicCamera` each new frame is processed once, as it arrives; with any other frame
    source (a render function) the node looks ``rate`` times per second.
    """

    def __init__(self, service: VisionService, camera: TopicCamera | None = None, save_dir: str | None = None,
                 world_frame: str = frames.WORLD, rate: float = 0.0, optical_frame: str = ""):
        self.service = service
        self.camera = camera
        self.rate = rate
        self.optical_frame = optical_frame
        self.world_frame = world_frame
        self.save_dir = Path(save_dir) if save_dir else None
        if self.save_dir is not None:
            self.save_dir.mkdir(parents=True, exist_ok=True)
        self._saved = 0
        # relative names: /vision/... in the root namespace; a second vision node can run in its own
        self.detections_pub = rospy.Publisher("vision/detections", Image, queue_size=1)
        self.poses_pub = rospy.Publisher("vision/object_poses", ObjectPoses, queue_size=10)
        service.add_listener(self.publish)
        self.get_pose_srv = rospy.Service("vision/get_object_pose", GetObjectPose, self.handle_get_object_pose)
        self.list_srv = rospy.Service("vision/list_objects", ListObjects, self.handle_list_objects)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="vision_frames", daemon=True)
        if camera is not None or rate > 0:
            self._thread.start()

    def _stamp(self, seconds: float):
        return rospy.Time.from_sec(seconds) if seconds > 0 else rospy.Time.now()

    def _pose_stamped(self, position, orientation, stamp) -> PoseStamped:
        msg = PoseStamped(pose=to_pose(position, orientation))
        msg.header.stamp, msg.header.frame_id = stamp, self.world_frame
        return msg

    # -- services ------------------------------------------------------------------------------------
    def handle_get_object_pose(self, request) -> GetObjectPoseResponse:
        answer = self.service.get_object_pose(request.object_name)
        response = GetObjectPoseResponse(found=answer.found, confidence=answer.confidence, reason=answer.reason)
        response.pose.header.stamp = self._stamp(answer.stamp)
        response.pose.header.frame_id = self.world_frame
        if answer.found:
            response.pose.pose = to_pose(answer.position, answer.orientation)
        else:
            response.pose.pose.orientation.w = 1.0
        return response

    def handle_list_objects(self, request) -> ListObjectsResponse:
        detections = self.service.list_objects()
        stamp = self._stamp(self.service.latest_stamp())
        return ListObjectsResponse(detections=[self.detection_msg(d, stamp) for d in detections])

    def detection_msg(self, det: Detection, stamp) -> DetectionMsg:
        return DetectionMsg(name=det.label, pose=self._pose_stamped(det.position, det.orientation, stamp),
                            confidence=det.confidence)

    # -- topics --------------------------------------------------------------------------------------
    def publish(self, result: FrameResult) -> None:
        if rospy.is_shutdown():
            return
        stamp = self._stamp(result.frame.stamp)
        known = {}
        for det in result.detections:
            if det.known and (det.label not in known or det.confidence > known[det.label].confidence):
                known[det.label] = det
        poses = ObjectPoses(names=list(known), poses=[to_pose(d.position, d.orientation) for d in known.values()])
        poses.header.stamp, poses.header.frame_id = stamp, self.world_frame
        self.poses_pub.publish(poses)
        annotated = annotate(result)
        optical = self.camera.frame_id if self.camera is not None else self.optical_frame
        self.detections_pub.publish(image_msg(annotated, "rgb8", stamp, optical))
        if self.save_dir is not None:
            path = self.save_dir / f"detections_{self._saved:05d}.png"
            cv2.imwrite(str(path), cv2.cvtColor(annotated, cv2.COLOR_RGB2BGR))
            self._saved += 1

    def _loop(self) -> None:
        """Process each new frame once, as it arrives (or look every ``1 / rate`` s at a render function)."""
        while not self._stop.is_set() and not rospy.is_shutdown():
            if self.camera is not None:
                if not self.camera.new_frame.wait(0.5):
                    continue
                self.camera.new_frame.clear()
            elif self.service.seconds_since_look() < 1.0 / self.rate:
                self._stop.wait(max(0.02, 1.0 / self.rate - self.service.seconds_since_look()))
                continue
            try:
                self.service.look()
            except Exception as err:  # noqa: BLE001 - keep going; the services report the failure
                rospy.logwarn_throttle(10.0, f"vision: frame failed: {type(err).__name__}: {err}")

    def shutdown(self) -> None:
        self._stop.set()
        self.get_pose_srv.shutdown()
        self.list_srv.shutdown()
        if self._thread.is_alive():
            self._thread.join(5.0)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vision_node", description="The vision node: finds the objects in a camera's "
                                 "RGB-D topics and serves their poses (see the module docstring for topics and "
                                 "parameters).")
    ap.add_argument("--camera", help="camera namespace (default /pr2/head_camera)")
    ap.add_argument("--model", help=f"model file (default {default_model_path()})")
    ap.add_argument("--max-age", type=float, help="seconds a result answers queries (default 0.5)")
    ap.add_argument("--save", metavar="DIR", help="write each annotated image as a PNG into DIR")
    ap.add_argument("--robots", help="robots the self-filter removes, comma-separated (default: every "
                                     "/<robot>/robot_description)")
    return ap


def _table_size(value) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in (value.split() if isinstance(value, str) else value))
    except (TypeError, ValueError):
        raise InputError(None, "~table_size", f"must be two numbers [x, y] in metres, got {value!r}") from None
    if x <= 0 or y <= 0:
        raise InputError(None, "~table_size", f"must be positive, got {value!r}")
    return x, y


def main(argv: list[str] | None = None) -> int:
    args = start_node("vision_node", __doc__, None if argv is None else argv[1:], parser())
    init_node("vision")
    try:
        camera_ns = args.camera or rospy.get_param("~camera", "/pr2/head_camera")
        world_frame = rospy.get_param("~world_frame", frames.WORLD)
        table_size = _table_size(rospy.get_param("~table_size", list(TABLE.size)))
        robots_param = args.robots if args.robots is not None else rospy.get_param("~robots", None)
        robots = ([r.strip() for r in str(robots_param).split(",") if r.strip()] if robots_param is not None
                  else described_robots())
        padding = float(rospy.get_param("~self_filter_padding", DEFAULT_PADDING_M))
        self_filter = robot_self_filter(robots, padding) if robots else None
        model = args.model or rospy.get_param("~model", "") or None
        max_age = args.max_age if args.max_age is not None else float(rospy.get_param("~max_age", 0.5))
        save = args.save or rospy.get_param("~save", "") or None
        buffer = tf2_ros.Buffer(rospy.Duration(30.0))
        listener = tf2_ros.TransformListener(buffer)  # noqa: F841 - fills the buffer while the node runs
        camera = TopicCamera(camera_ns, buffer, rospy.get_param("~table_frame", frames.TABLE), table_size,
                             self_filter, world_frame, float(rospy.get_param("~tf_timeout", 1.0)))
        service = VisionService(camera, model, max_age=max_age)
        node = VisionNode(service, camera, save, world_frame)
    except InputError as err:
        rospy.logfatal(f"vision: {err}")
        print(f"vision_node: error: {err}", file=sys.stderr)
        return 2
    rospy.loginfo(f"vision: {', '.join(service.objects)} (model {service.model.file}) from {camera_ns}; "
                  f"self-filter: {', '.join(robots) or 'none'}; pid {os.getpid()}")
    rospy.spin()
    node.shutdown()
    return 0
