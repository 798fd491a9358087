"""Estimates as standard ROS messages (rclpy message classes; no rclpy import).

Covariances follow the ROS convention (row-major 6x6 over x, y, z, rotation about x, y, z); the
filter is planar, so z carries the tag-height uncertainty and the unknown orientation a large
variance.
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from .bag.bagio import stamp_parts
from .filter.motion import position_covariance
from .filter.tracker import Estimate

UNKNOWN_ORIENTATION_VARIANCE = 1e6  # rad^2: "no information" for consumers that read it
UNKNOWN_VELOCITY_VARIANCE = 1e6


def stamp_header(stamp: float, frame_id: str) -> Header:
    """A Header at `stamp` seconds."""
    header = Header(frame_id=frame_id)
    header.stamp.sec, header.stamp.nanosec = stamp_parts(stamp)
    return header


def pose_covariance(estimate: Estimate, tag_height_sigma: float) -> list[float]:
    """Row-major 6x6 pose covariance: x, y from P, z from the tag height, orientation unknown."""
    cov = np.zeros((6, 6))
    cov[:2, :2] = position_covariance(estimate.P)
    cov[2, 2] = tag_height_sigma**2
    cov[3, 3] = cov[4, 4] = cov[5, 5] = UNKNOWN_ORIENTATION_VARIANCE
    return cov.ravel().tolist()


def twist_covariance(estimate: Estimate) -> list[float]:
    """Row-major 6x6 twist covariance: vx, vy from P; the rest unknown."""
    cov = np.diag([0.0, 0.0] + [UNKNOWN_VELOCITY_VARIANCE] * 4)
    cov[:2, :2] = estimate.P[np.ix_([1, 3], [1, 3])]
    return cov.ravel().tolist()


def pose_message(estimate: Estimate, frame_id: str, tag_height: float,
                 tag_height_sigma: float) -> PoseWithCovarianceStamped:
    """fused_pose / wsn_pose message of an estimate."""
    msg = PoseWithCovarianceStamped(header=stamp_header(estimate.stamp, frame_id))
    msg.pose.pose.position.x = float(estimate.x[0])
    msg.pose.pose.position.y = float(estimate.x[2])
    msg.pose.pose.position.z = float(tag_height)
    msg.pose.pose.orientation.w = 1.0
    msg.pose.covariance = pose_covariance(estimate, tag_height_sigma)
    return msg


def odometry_message(estimate: Estimate, frame_id: str, child_frame_id: str, tag_height: float,
                     tag_height_sigma: float) -> Odometry:
    """odometry message: pose and world-frame velocity with covariances."""
    pose = pose_message(estimate, frame_id, tag_height, tag_height_sigma)
    msg = Odometry(header=pose.header, child_frame_id=child_frame_id)
    msg.pose = pose.pose
    msg.twist.twist.linear.x = float(estimate.x[1])
    msg.twist.twist.linear.y = float(estimate.x[3])
    msg.twist.covariance = twist_covariance(estimate)
    return msg


def anchor_markers(anchors: dict[str, tuple[float, float, float]], frame_id: str) -> MarkerArray:
    """Anchor positions as spheres with text labels, for RViz / Foxglove."""
    markers = MarkerArray()
    for index, (name, xyz) in enumerate(sorted(anchors.items())):
        for kind, namespace in ((Marker.SPHERE, "anchors"), (Marker.TEXT_VIEW_FACING, "labels")):
            marker = Marker(header=Header(frame_id=frame_id), ns=namespace, id=index, type=kind,
                            action=Marker.ADD, text=name if kind == Marker.TEXT_VIEW_FACING else "")
            marker.pose.position.x, marker.pose.position.y = float(xyz[0]), float(xyz[1])
            marker.pose.position.z = float(xyz[2]) + (0.25 if kind == Marker.TEXT_VIEW_FACING else 0)
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = marker.scale.z = 0.2
            marker.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0)
            markers.markers.append(marker)
    return markers


def covariance_ellipse(estimate: Estimate, frame_id: str, tag_id: str, index: int,
                       tag_height: float) -> Marker:
    """The 2-sigma position ellipse of a tag as a flat cylinder marker."""
    values, vectors = np.linalg.eigh(position_covariance(estimate.P))
    yaw = math.atan2(vectors[1, 1], vectors[0, 1])
    marker = Marker(header=stamp_header(estimate.stamp, frame_id), ns=f"{tag_id}/covariance",
                    id=index, type=Marker.CYLINDER, action=Marker.ADD)
    marker.pose.position.x, marker.pose.position.y = float(estimate.x[0]), float(estimate.x[2])
    marker.pose.position.z = float(tag_height)
    marker.pose.orientation.z, marker.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    marker.scale.x = 4.0 * math.sqrt(max(values[1], 0.0))
    marker.scale.y = 4.0 * math.sqrt(max(values[0], 0.0))
    marker.scale.z = 0.02
    marker.color = ColorRGBA(r=0.1, g=0.4, b=1.0, a=0.4)
    return marker
