"""people_detector and video_source nodes spun in-process on real rclpy: frames in, detections out."""
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from std_msgs.msg import Header

from people_detector import descriptor, detections, evaluation, imaging, ssd
from people_detector.detector_node import PeopleDetectorNode
from people_detector.params import ParameterError
from people_detector.video_source_node import VideoSourceNode

FIXTURES = Path(__file__).parent / "fixtures" / "tud_campus"
CALIBRATION = Path(__file__).parents[1] / "src" / "people_detector" / "config" / "camera_calibration.yaml"
FRAME = cv2.imread(str(FIXTURES / "000001.jpg"))
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def ros():
    """A private rclpy context with an executor spinning in the background; yields a node factory."""
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = []

    def add(factory, **kwargs):
        node = factory(context=context, **kwargs)
        executor.add_node(node)
        nodes.append(node)
        return node

    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield add
    executor.shutdown()
    thread.join(timeout=5)
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown(context=context)


class Probe:
    """A test node that publishes images and records what comes back."""

    def __init__(self, ros, image_topic="camera/image_raw", kind=Image):
        self.node = ros(Node, node_name="probe")
        self.images = self.node.create_publisher(kind, image_topic, qos_profile_sensor_data)
        self.clouds, self.diagnostics = [], []
        self.node.create_subscription(PointCloud2, "camera/detections", self.clouds.append, RELIABLE)
        self.node.create_subscription(DiagnosticArray, "diagnostics", self.diagnostics.append, 10)

    def connect(self):
        wait_for(lambda: self.images.get_subscription_count() > 0)
        wait_for(lambda: self.node.count_publishers("camera/detections") > 0)


def wait_for(condition, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def image_msg(frame, sec, encoding="bgr8"):
    header = Header(stamp=Time(sec=sec, nanosec=500), frame_id="camera_optical")
    return Image(header=header, **imaging.bgr_to_image_fields(frame, encoding))


@pytest.fixture(autouse=True)
def private_model_cache(tmp_path, monkeypatch):
    """The SSD text graph is generated into a per-test cache, not the user's."""
    monkeypatch.setenv(ssd.CACHE_ENV, str(tmp_path / "cache"))


def test_image_in_detections_out_with_the_image_stamp(ros):
    detector = ros(PeopleDetectorNode)
    probe = Probe(ros)
    probe.connect()
    probe.images.publish(image_msg(FRAME, 41, "rgb8"))
    wait_for(lambda: probe.clouds)
    cloud = probe.clouds[0]
    assert (cloud.header.stamp.sec, cloud.header.stamp.nanosec) == (41, 500)
    assert cloud.header.frame_id == "camera_optical"
    assert len(detections.decode(cloud)) >= 3 and detector.processed == 1
    descriptors = detections.decode_appearance(cloud)
    assert descriptors.shape == (len(detections.decode(cloud)), descriptor.LENGTH)
    assert np.allclose((descriptors ** 2).sum(axis=1), len(descriptor.PARTS), atol=1e-4)


@pytest.mark.parametrize("backend, found", [("ssd", 5), ("hog", 3)])
def test_each_backend_finds_the_people_of_a_real_frame(ros, backend, found):
    ros(PeopleDetectorNode, parameter_overrides=[Parameter("backend", value=backend)])
    probe = Probe(ros)
    probe.connect()
    probe.images.publish(image_msg(FRAME, 77))
    wait_for(lambda: probe.clouds)
    cloud = probe.clouds[0]
    assert (cloud.header.stamp.sec, cloud.header.stamp.nanosec) == (77, 500)
    truth = evaluation.read_mot(FIXTURES / "gt.txt")[1]
    hits = evaluation.match_frame(detections.decode(cloud), truth)  # boxes at IoU >= 0.5
    assert hits.true_positives >= found


def test_empty_scene_gives_an_empty_cloud_and_bad_images_are_counted(ros):
    detector = ros(PeopleDetectorNode, parameter_overrides=[Parameter("diagnostics_period_s", value=0.2)])
    probe = Probe(ros)
    probe.connect()
    broken = image_msg(FRAME, 1)
    broken.data = bytes(broken.data[:-7])
    probe.images.publish(broken)
    wait_for(lambda: sum(detector.rejected.values()) == 1)
    probe.images.publish(image_msg(FRAME[:, :, :] * 0, 2))
    wait_for(lambda: probe.clouds)
    assert probe.clouds[0].width == 0 and probe.clouds[0].header.stamp.sec == 2
    assert detector.rejected == {imaging.SIZE_MISMATCH: 1}
    wait_for(lambda: any(dict(_values(d)).get("rejected") == "1" for d in probe.diagnostics))
    values = dict(_values(probe.diagnostics[-1]))
    assert {"input_fps", "processed_fps", "latency_ms", "dropped", "rejected",
            "rejected_size_mismatch"} <= set(values)


def _values(diagnostics):
    return [(kv.key, kv.value) for status in diagnostics.status for kv in status.values]


def test_compressed_transport_and_debug_image(ros):
    ros(PeopleDetectorNode, parameter_overrides=[Parameter("image_transport", value="compressed"),
                                                 Parameter("publish_debug_image", value=True)])
    probe = Probe(ros, "camera/image_raw/compressed", CompressedImage)
    debug = []
    probe.node.create_subscription(Image, "camera/debug_image", debug.append, qos_profile_sensor_data)
    probe.connect()
    wait_for(lambda: probe.node.count_publishers("camera/debug_image") > 0)
    header = Header(stamp=Time(sec=9), frame_id="camera_optical")
    probe.images.publish(CompressedImage(header=header, format="jpeg", data=(FIXTURES / "000024.jpg").read_bytes()))
    wait_for(lambda: probe.clouds and debug)
    assert probe.clouds[0].header.stamp.sec == debug[0].header.stamp.sec == 9
    drawn = imaging.image_to_bgr(debug[0])
    assert drawn.shape == FRAME.shape and (drawn == (0, 255, 0)).all(axis=2).sum() > 100  # green boxes


def test_burst_drops_stale_frames_and_processes_the_newest(ros):
    slow = [Parameter("backend", value="hog"), Parameter("min_person_height_px", value=96.0),
            Parameter("win_stride_px", value=4),
            Parameter("scale_step", value=1.05)]  # HOG's full-resolution, fine search: ~10x slower
    detector = ros(PeopleDetectorNode, parameter_overrides=slow)
    probe = Probe(ros)
    probe.connect()
    burst = 12
    for sec in range(1, burst + 1):
        probe.images.publish(image_msg(FRAME, sec))
        time.sleep(0.005)
    wait_for(lambda: detector.received > 0 and detector.processed + detector.dropped == detector.received
             and probe.clouds and len(probe.clouds) == detector.processed and probe.clouds[-1].header.stamp.sec == burst, 60)
    assert detector.dropped >= 1 and detector.processed < detector.received
    stamps = [c.header.stamp.sec for c in probe.clouds]
    assert stamps == sorted(stamps) and stamps[-1] == burst


@pytest.mark.parametrize("name, value", [("image_transport", "theora"), ("roi_px", [0, 0, -5, 5]),
                                         ("scale_step", 0.9), ("diagnostics_period_s", 0.0),
                                         ("backend", "yolo"), ("ssd_score_threshold", 0.0),
                                         ("ssd_input_width_px", 8)])
def test_bad_parameters_name_themselves(ros, name, value):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        ros(PeopleDetectorNode, parameter_overrides=[Parameter(name, value=value)])


def write_video(path, frames, fps=25):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (640, 480))
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def test_video_source_feeds_the_detector_with_camera_info(ros, tmp_path):
    video = write_video(tmp_path / "clip.avi", [cv2.imread(str(p)) for p in sorted(FIXTURES.glob("*.jpg"))])
    probe = Probe(ros)
    infos, images = [], []
    probe.node.create_subscription(CameraInfo, "camera/camera_info", infos.append, qos_profile_sensor_data)
    probe.node.create_subscription(Image, "camera/image_raw", images.append, qos_profile_sensor_data)
    ros(PeopleDetectorNode)
    wait_for(lambda: probe.node.count_publishers("camera/detections") > 0)
    source_params = [Parameter("source", value=str(video)), Parameter("rate_hz", value=5.0),
                     Parameter("camera_info_file", value=str(CALIBRATION))]
    wait_for(lambda: probe.node.count_subscribers("camera/image_raw") >= 2)
    source = ros(VideoSourceNode, parameter_overrides=source_params)
    wait_for(lambda: source.done.done() and len(probe.clouds) == 3)
    assert source.done.result() == 3 and len(images) == 3 and len(infos) == 3
    assert [c.header.stamp for c in probe.clouds] == [i.header.stamp for i in images] == [i.header.stamp for i in infos]
    assert infos[0].k[0] == pytest.approx(554.26) and (infos[0].width, infos[0].height) == (640, 480)
    assert infos[0].header.frame_id == "camera_optical_frame"
    assert sum(len(detections.decode(c)) for c in probe.clouds) >= 6


def test_video_source_loops_and_compresses(ros, tmp_path):
    video = write_video(tmp_path / "clip.avi", [FRAME, FRAME])
    probe = Probe(ros, "camera/image_raw/compressed", CompressedImage)
    got, infos = [], []
    probe.node.create_subscription(CompressedImage, "camera/image_raw/compressed", got.append, qos_profile_sensor_data)
    probe.node.create_subscription(CameraInfo, "camera/camera_info", infos.append, qos_profile_sensor_data)
    source = ros(VideoSourceNode, parameter_overrides=[
        Parameter("source", value=str(video)), Parameter("rate_hz", value=50.0), Parameter("loop", value=True),
        Parameter("image_transport", value="compressed"), Parameter("compressed_format", value="png")])
    wait_for(lambda: len(got) >= 5)
    assert not source.done.done() and got[0].format == "png"
    assert imaging.compressed_to_bgr(got[0]).shape == FRAME.shape
    assert (infos[0].width, infos[0].height) == (640, 480) and not any(infos[0].k)  # uncalibrated


@pytest.mark.parametrize("name, value", [("source", ""), ("source", "/no/such/video.mp4"),
                                         ("camera_info_file", "/no/such/calibration.yaml"),
                                         ("encoding", "yuv422"), ("jpeg_quality", 0), ("rate_hz", -1.0)])
def test_video_source_bad_parameters_name_themselves(ros, tmp_path, name, value):
    video = write_video(tmp_path / "clip.avi", [FRAME])
    params = {"source": str(video), name: value}
    with pytest.raises(ParameterError, match=f"'{name}'"):
        ros(VideoSourceNode, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
