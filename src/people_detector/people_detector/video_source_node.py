"""`video_source` node: a video file or camera device published as camera images plus CameraInfo."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header

from . import imaging
from .calibration import CalibrationError, Calibration, load_calibration, uncalibrated
from .cli import declare_parameters, run_node
from .params import Param, ParameterError, require
from .video import VideoError, VideoReader

PARAMS: dict[str, Param] = {
    "source": Param("", "video file path, camera device path (/dev/video0) or device index (0)",
                    "not empty"),
    "rate_hz": Param(0.0, "publishing rate, frames/s; 0 = the source's own frame rate", ">= 0"),
    "loop": Param(False, "start the video file again at its end (otherwise the node exits)"),
    "image_transport": Param("raw", "'raw' publishes camera/image_raw (Image), 'compressed' "
                                    "camera/image_raw/compressed (CompressedImage)",
                             "'raw' or 'compressed'"),
    "encoding": Param("bgr8", "Image encoding", f"one of {', '.join(imaging.ENCODINGS)}"),
    "compressed_format": Param("jpeg", "CompressedImage format", "jpeg or png"),
    "jpeg_quality": Param(90, "JPEG quality", "in 1..100"),
    "camera_info_file": Param("", "ROS camera calibration YAML; empty = uncalibrated (size only, "
                                  "K = 0)"),
    "frame_id": Param("camera_optical_frame", "frame_id of the images and CameraInfo (camera "
                                              "optical frame)"),
}


class VideoSourceNode(Node):
    """Publishes frames at a fixed rate with a CameraInfo of the same stamp."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("video_source", **kwargs)
        self.done = Future()
        self.p = declare_parameters(self, PARAMS)
        self._check(self.p)
        try:
            self._reader = VideoReader(self.p["source"], loop=self.p["loop"])
        except VideoError as exc:
            raise ParameterError(f"parameter 'source': {exc}") from None
        self._calibration = self._load_calibration(self.p["camera_info_file"])
        compressed = self.p["image_transport"] == "compressed"
        self._image = (self.create_publisher(CompressedImage, "camera/image_raw/compressed", qos_profile_sensor_data)
                       if compressed else self.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data))
        self._info = self.create_publisher(CameraInfo, "camera/camera_info", qos_profile_sensor_data)
        self.published = 0
        rate = self.p["rate_hz"] or self._reader.fps
        self.create_timer(1.0 / rate, self._tick)
        self.get_logger().info(f"publishing '{self.p['source']}' at {rate:.1f} frames/s")

    @staticmethod
    def _check(p: dict[str, Any]) -> None:
        require("source", bool(p["source"]), "a video file, device path or device index", p["source"])
        require("rate_hz", p["rate_hz"] >= 0, ">= 0", p["rate_hz"])
        require("image_transport", p["image_transport"] in ("raw", "compressed"), "'raw' or 'compressed'",
                p["image_transport"])
        require("encoding", p["encoding"] in imaging.ENCODINGS, f"one of {', '.join(imaging.ENCODINGS)}",
                p["encoding"])
        require("compressed_format", p["compressed_format"] in imaging.COMPRESSED_FORMATS, "jpeg or png",
                p["compressed_format"])
        require("jpeg_quality", 1 <= p["jpeg_quality"] <= 100, "in 1..100", p["jpeg_quality"])

    @staticmethod
    def _load_calibration(path: str) -> Optional[Calibration]:
        try:
            return load_calibration(Path(path)) if path else None
        except CalibrationError as exc:
            raise ParameterError(f"parameter 'camera_info_file': {exc}") from None

    def destroy_node(self) -> None:
        """Release the video, then the node."""
        self._reader.close()
        super().destroy_node()

    def _tick(self) -> None:
        if self.done.done():
            return
        frame = self._reader.read()
        if frame is None:
            self.get_logger().info(f"end of '{self.p['source']}' after {self.published} frames")
            self.done.set_result(self.published)
            return
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.p["frame_id"])
        self._image.publish(self._image_msg(frame, header))
        calibration = self._calibration or uncalibrated(frame.shape[1], frame.shape[0])
        self._info.publish(CameraInfo(header=header, **calibration.camera_info_fields()))
        self.published += 1

    def _image_msg(self, frame: Any, header: Header) -> Any:
        if self.p["image_transport"] == "compressed":
            data = imaging.bgr_to_compressed(frame, self.p["compressed_format"], self.p["jpeg_quality"])
            return CompressedImage(header=header, format=self.p["compressed_format"], data=data)
        return Image(header=header, **imaging.bgr_to_image_fields(frame, self.p["encoding"]))


def main(argv: Optional[list[str]] = None) -> int:
    """Console entry point of `video_source`."""
    return run_node("video_source", __doc__.splitlines()[0], VideoSourceNode, PARAMS, argv)


if __name__ == "__main__":
    raise SystemExit(main())
