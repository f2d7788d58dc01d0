"""Each stage of the vision pipeline on frames rendered from the sim (real pybullet, real OpenCV, the
shipped SVM): the Kinect-like camera, the depth background, the regions, the features, the classifier
and the localisation."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pybullet as p
import pytest

from multi_robot_task_tree.camera import pixels_to_world, world_to_pixels
from multi_robot_task_tree.objects import OBJECT_NAMES, OBJECTS
from multi_robot_task_tree.table import TABLE
from multi_robot_task_tree.vision.classifier import UNKNOWN
from multi_robot_task_tree.vision.features import FeatureExtractor, FeatureSettings, hog
from multi_robot_task_tree.vision.pipeline import VisionPipeline, annotate, place_labels
from multi_robot_task_tree.vision.regions import RegionSettings, find_regions
from multi_robot_task_tree.vision.synthetic.dataset import Distractor, PlacedObject, SceneLayout, Studio
from multi_robot_task_tree.vision.synthetic.rendering import Lighting

pytestmark = pytest.mark.slow  # the renderer

# five objects in clear view of the PR2's head camera, away from its arm (on the -y side)
FIVE = [PlacedObject("Cup", -0.15, 0.20, 0.4), PlacedObject("Tea", 0.10, 0.05, 1.1),
        PlacedObject("Left_Bread", 0.25, 0.30, 0.3), PlacedObject("Meat", 0.05, 0.35, 0.0),
        PlacedObject("Lettuce", -0.05, -0.02, 0.7)]


@pytest.fixture(scope="module")
def studio():
    s = Studio()
    yield s
    s.close()


def regions_of(studio: Studio, layout: SceneLayout, settings: RegionSettings | None = None):
    scene = studio.render(layout)
    background = studio.background(layout.pr2_base_y)
    return scene, find_regions(scene.frame, background.foreground(scene.frame.depth), settings)


def test_the_camera_is_a_kinect_v1_with_metric_depth(studio):
    scene = studio.render(SceneLayout([]))
    frame = scene.frame
    k = frame.intrinsics
    assert frame.rgb.shape == (480, 640, 3) and frame.depth.shape == (480, 640)
    assert frame.depth.dtype == np.float32
    assert math.degrees(2 * math.atan(k.width / 2 / k.fx)) == pytest.approx(57.0, abs=0.1)
    # depth is metres along the optical axis: compare with the ray's intersection with the table plane
    table = scene.segmentation == studio.rig(0.0).world.table_body
    table[400:] = False  # the top only: not its near edge face
    rows, cols = np.nonzero(table)
    pick = np.linspace(0, len(rows) - 1, 25).astype(int)
    rot = np.array(p.getMatrixFromQuaternion(frame.optical_pose[1])).reshape(3, 3)
    origin = np.array(frame.optical_pose[0])
    for r, c in zip(rows[pick], cols[pick], strict=True):
        ray = rot @ np.array([(c - k.cx) / k.fx, (r - k.cy) / k.fy, 1.0])  # optical z = 1
        expected = (TABLE.top_z - origin[2]) / ray[2]
        assert frame.depth[r, c] == pytest.approx(expected, abs=0.002)


def test_back_projection_agrees_with_the_sim_camera(studio):
    frame = studio.render(SceneLayout([])).frame
    camera = studio.camera
    cols, rows = np.array([0.0, 319.5, 600.0]), np.array([10.0, 239.5, 470.0])
    depth = np.array([1.1, 0.9, 0.7])
    ours = pixels_to_world(cols, rows, depth, frame.intrinsics, frame.optical_pose)
    from multi_robot_task_tree.sim.camera import CameraFrame
    sim_frame = CameraFrame(frame.rgb, frame.depth, np.zeros((1, 1), np.int32),
                            studio.rig(0.0).world.camera_link_pose(), frame.intrinsics)
    for i in range(3):
        assert ours[i] == pytest.approx(camera.pixel_to_world(sim_frame, cols[i], rows[i], depth[i]), abs=1e-6)
    assert world_to_pixels(ours, frame.intrinsics, frame.optical_pose) == pytest.approx(np.stack((cols, rows), 1))


def test_the_empty_table_has_no_regions(studio):
    scene, regions = regions_of(studio, SceneLayout([]))
    assert regions == []
    foreground = studio.background(0.0).foreground(scene.frame.depth)
    table = scene.segmentation == studio.rig(0.0).world.table_body
    table[455:] = False  # the top only, not its near edge face (below the top: no region can come of it)
    assert table.sum() > 100_000
    # the table's geometry predicts the rendered table top exactly: not one pixel of it is foreground
    assert (foreground & table).sum() == 0


def test_background_subtraction_finds_exactly_the_placed_objects(studio):
    scene, regions = regions_of(studio, SceneLayout(FIVE))
    truths = [scene.region_truth(r) for r in regions]
    assert sorted(name for name, _ in truths) == sorted(o.name for o in FIVE)
    assert all(share > 0.97 for _, share in truths)
    for region, (name, _) in zip(regions, truths, strict=True):  # each region covers its object
        body = next(b for b, n in scene.bodies.items() if n == name)
        assert region.area >= 0.85 * int((scene.segmentation == body).sum())


def test_objects_one_centimetre_apart_are_cut_into_two_regions(studio):
    # tea_time_1's Left_Bread / Right_Bread pair: 1 cm apart; from the head one overlaps the other
    pair = SceneLayout([PlacedObject("Left_Bread", 0.33, 0.25, 0.0), PlacedObject("Right_Bread", 0.42, 0.25, 0.0)])
    scene, regions = regions_of(studio, pair)
    assert sorted(scene.region_truth(r)[0] for r in regions) == ["Left_Bread", "Right_Bread"]
    _, merged = regions_of(studio, pair, RegionSettings(chroma_edge=9.0, depth_edge=9.0))
    assert len(merged) == 1  # without the colour/depth cuts the two are one component


def test_opening_and_closing_remove_specks_and_fill_holes(studio):
    scene = studio.render(SceneLayout(FIVE[:3]))
    clean = studio.background(0.0).foreground(scene.frame.depth)
    rng = np.random.default_rng(5)
    noisy = clean.copy()
    specks = rng.random(clean.shape) < 0.002
    noisy[specks & ~clean] = True  # isolated foreground pixels on the table
    holes = rng.random(clean.shape) < 0.02
    noisy[holes & clean] = False  # pinholes inside the objects
    expected = find_regions(scene.frame, clean)
    got = find_regions(scene.frame, noisy)
    assert len(got) == len(expected) == 3
    for a, b in zip(sorted(got, key=lambda r: r.bbox), sorted(expected, key=lambda r: r.bbox), strict=True):
        assert abs(a.area - b.area) <= 0.03 * b.area


def test_the_centre_of_a_known_object_is_found_within_half_a_centimetre(studio, model):
    for obj in (PlacedObject("Cup", -0.10, 0.10, 0.0), PlacedObject("Tea", 0.25, -0.05, 0.8)):
        scene = studio.render(SceneLayout([obj]))
        result = VisionPipeline(model, studio.background(0.0)).process(scene.frame)
        det = result.best(obj.name)
        assert det is not None
        centre, _ = scene.truth[obj.name]
        assert math.dist(det.position, centre) < 0.005
        # the raw mean of the visible points lies on the surface seen, above and in front of the centre
        assert det.location.centroid[2] > centre[2] + 0.005
        assert det.location.top_z == pytest.approx(centre[2] + OBJECTS[obj.name].half_height, abs=0.003)


@pytest.mark.parametrize("lighting", [Lighting(), Lighting((0.6, -0.5, 0.6), (1.0, 0.9, 0.8), 0.45, 0.5, 0.1, True)],
                         ids=["default light", "warm side light with shadows"])
def test_every_object_is_classified_alone(studio, model, lighting):
    pipeline = VisionPipeline(model, studio.background(0.0))
    for i, name in enumerate(OBJECT_NAMES):
        obj = PlacedObject(name, -0.1 + 0.05 * i, 0.25 - 0.07 * i, 0.9 * i)
        result = pipeline.process(studio.render(SceneLayout([obj], lighting)).frame)
        labels = [(d.label, round(d.confidence, 2)) for d in result.detections]
        assert [d.label for d in result.detections] == [name], labels
        assert result.detections[0].confidence >= 0.5


def test_things_that_are_no_known_object_are_unknown(studio, model):
    pipeline = VisionPipeline(model, studio.background(0.0))
    novel = [Distractor("sphere", (0.03,), (0.6, 0.1, 0.8), 0.0, 0.15, 0.0),
             Distractor("box", (0.05, 0.02, 0.03), (0.1, 0.8, 0.8), 0.2, -0.1, 0.5)]
    result = pipeline.process(studio.render(SceneLayout([PlacedObject("Tea", 0.2, 0.3, 0.3)], distractors=novel)).frame)
    assert sorted(d.label for d in result.detections) == ["Tea", UNKNOWN, UNKNOWN]
    # without the self-filter the arm over the table is seen, and called unknown too
    arm = SceneLayout([PlacedObject("Sugar", 0.25, 0.2, 0.0)], pr2_gripper=(-0.2, 0.0, 0.70), self_filter=False)
    scene = studio.render(arm)
    result = pipeline.process(scene.frame)
    assert [d.label for d in result.detections if d.known] == ["Sugar"]
    assert any(scene.region_truth(d.region)[0] == UNKNOWN for d in result.detections)


def test_features_have_their_groups_and_colour_histograms_sum_to_one(studio):
    scene, regions = regions_of(studio, SceneLayout(FIVE[:2]))
    extractor = FeatureExtractor()
    hog_n, colour_n, geometry_n = extractor.groups()
    for region in regions:
        v = extractor(scene.frame, region)
        assert v.shape == (extractor.length,) and np.isfinite(v).all()
        s = extractor.settings
        hs = v[hog_n:hog_n + s.hue_bins * s.saturation_bins]
        val = v[hog_n + s.hue_bins * s.saturation_bins:hog_n + colour_n]
        assert hs.sum() == pytest.approx(1.0, abs=1e-5) and val.sum() == pytest.approx(1.0, abs=1e-5)
        assert v[-geometry_n] > 0.005  # the top face's height above the table, from depth
        assert np.array_equal(v, extractor(scene.frame, region))
    assert len(FeatureExtractor(FeatureSettings(geometry=False)).groups()) == 2


def test_hog_votes_along_the_gradient():
    settings = FeatureSettings()
    vertical_edge = np.zeros((32, 32), np.uint8)
    vertical_edge[:, 16:] = 200  # gradient along x: orientation 0 deg, the first bin
    horizontal_edge = vertical_edge.T.copy()  # gradient along y: 90 deg, the middle bin
    for image, expected_bin in ((vertical_edge, 0), (horizontal_edge, settings.hog_bins // 2)):
        blocks = hog(image, settings).reshape(-1, 4, settings.hog_bins)
        assert int(np.argmax(blocks.sum(axis=(0, 1)))) == expected_bin
    assert np.abs(hog(np.zeros((32, 32), np.uint8), settings)).max() == 0.0


def test_the_annotated_image_marks_each_detection(studio, model):
    scene = studio.render(SceneLayout(FIVE[:2]))
    result = VisionPipeline(model, studio.background(0.0)).process(scene.frame)
    image = annotate(result)
    assert image.shape == scene.frame.rgb.shape
    for det in result.detections:
        x, y, w, h = det.region.bbox
        box = (slice(max(0, y - 2), y + h + 2), slice(max(0, x - 2), x + w + 2))
        assert not np.array_equal(image[box], scene.frame.rgb[box])
    assert result.times.total > 0


def test_labels_of_close_objects_neither_overlap_nor_leave_the_image():
    # tea_time_1's far corner: four objects a few pixels apart, two at the image's top edge
    boxes = [(141, 36, 40, 22), (188, 28, 36, 20), (135, 64, 40, 30), (180, 58, 45, 36), (600, 2, 38, 30)]
    sizes = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)[0]
             for t in ("Lettuce 0.99", "Right_Bread 0.99", "Meat 0.99", "Left_Bread 0.98", "Sugar 0.97")]
    labels = place_labels(boxes, sizes, 640, 480)
    for (x, y, w, h), (tw, th) in zip(labels, sizes, strict=True):
        assert 0 <= x and x + w <= 640 and 0 <= y and y + h <= 480  # whole: not cut at the edge
        assert w >= tw and h >= th
    for i, a in enumerate(labels):
        for b in labels[i + 1:]:
            assert a[0] >= b[0] + b[2] or b[0] >= a[0] + a[2] or a[1] >= b[1] + b[3] or b[1] >= a[1] + a[3], (a, b)
