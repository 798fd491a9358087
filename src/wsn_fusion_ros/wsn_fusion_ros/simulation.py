"""Seeded scenarios of the paper's experiment (Sec. V, Fig. 4): ranges, detections, ground truth.

A hallway 2.5 m x 20 m with five anchors on the walls and a camera at one end looking down it
(image plane parallel to x). A person walks away from the camera (Fig. 4b) or towards it
(Fig. 4c), weaving a little, with the tag in the right hand. Ranging is sequential over the
anchors with Gaussian noise plus positive multipath (NLOS) outliers; detections are the projected
body centre with pixel noise and lens distortion, with misses and occasional false positives.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from people_detector.detections import Box

from .camera import CameraModel, look_at_orientation
from .tracker import RangeMeasurement

START_STAMP = 1_700_000_000.0
IMAGE_SIZE = (640, 480)


@dataclass(frozen=True)
class Person:
    """A walker: body-centre path and where the tag sits relative to the body."""

    start: tuple[float, float]
    end: tuple[float, float]
    speed: float = 1.2
    weave_amplitude: float = 0.35
    weave_period: float = 6.0
    hand_offset: float = 0.15
    start_time: float = 0.0

    @property
    def duration(self) -> float:
        """Seconds from start to end."""
        return float(np.linalg.norm(np.subtract(self.end, self.start))) / self.speed

    def heading(self) -> np.ndarray:
        """Unit walking direction in the floor plane."""
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)

    def body(self, t: float) -> np.ndarray:
        """Body centre (x, y) at time t (s after the scenario start)."""
        s = np.clip(t - self.start_time, 0.0, self.duration)
        h = self.heading()
        lateral = np.array([h[1], -h[0]])
        weave = self.weave_amplitude * np.sin(2 * np.pi * s / self.weave_period)
        return np.asarray(self.start) + h * self.speed * s + lateral * weave

    def tag(self, t: float) -> np.ndarray:
        """Tag (x, y) at time t: carried in the right hand, beside the body."""
        h = self.heading()
        return self.body(t) + self.hand_offset * np.array([h[1], -h[0]])


@dataclass(frozen=True)
class Scenario:
    """Everything that is fixed in a run: anchors, camera, the people, the noise figures."""

    name: str
    anchors: dict[str, tuple[float, float, float]]
    camera_position: tuple[float, float, float]
    camera_target: tuple[float, float, float]
    people: tuple[Person, ...]
    tag_height: float = 1.0
    body_centre_height: float = 0.9
    body_height: float = 1.75
    intrinsics: tuple[float, float, float, float] = (500.0, 500.0, 320.0, 240.0)
    distortion: tuple[float, ...] = (-0.05, 0.01, 0.0, 0.0, 0.0)
    range_sigma: float = 0.45
    outlier_probability: float = 0.05
    outlier_max: float = 3.0
    ranging_rate: float = 30.0
    camera_rate: float = 15.0
    pixel_sigma: float = 4.0
    miss_probability: float = 0.1
    false_positive_probability: float = 0.05
    min_box_height: float = 40.0
    truth_rate: float = 30.0
    seed: int = 1

    @property
    def duration(self) -> float:
        """Seconds until the last person has finished walking."""
        return max(p.start_time + p.duration for p in self.people)

    def camera(self) -> CameraModel:
        """The scenario's camera model."""
        fx, fy, cx, cy = self.intrinsics
        return CameraModel.from_pose([fx, 0, cx, 0, fy, cy, 0, 0, 1], self.distortion,
                                     self.camera_position,
                                     look_at_orientation(self.camera_position, self.camera_target))


@dataclass
class SimulatedRun:
    """The measurements and truth of one run, stamps in seconds of ROS time."""

    scenario: Scenario
    ranges: list[RangeMeasurement] = field(default_factory=list)
    frames: list[tuple[float, list[Box]]] = field(default_factory=list)
    truth: list[tuple[float, float, float, float]] = field(default_factory=list)


HALLWAY_ANCHORS = {
    "anchor_1": (0.0, 2.0, 2.2),
    "anchor_2": (2.5, 6.0, 2.2),
    "anchor_3": (0.0, 10.0, 2.2),
    "anchor_4": (2.5, 14.0, 2.2),
    "anchor_5": (0.0, 18.0, 2.2),
}


def hallway(direction: str, seed: int = 1) -> Scenario:
    """The paper's hallway: a person walking `away` from the camera (Fig. 4b) or `towards` it."""
    near, far = (1.25, 1.5), (1.25, 18.5)
    start, end = (near, far) if direction == "away" else (far, near)
    return Scenario(name=f"hallway_{direction}", anchors=HALLWAY_ANCHORS,
                    camera_position=(1.25, -1.0, 1.4), camera_target=(1.25, 20.0, 1.4),
                    people=(Person(start=start, end=end),), seed=seed)


SCENARIOS = {"hallway_away": lambda seed: hallway("away", seed),
             "hallway_towards": lambda seed: hallway("towards", seed)}


def simulate(scenario: Scenario) -> SimulatedRun:
    """Draw one seeded run of the scenario."""
    rng = np.random.default_rng(scenario.seed)
    run = SimulatedRun(scenario)
    person = scenario.people[0]
    run.ranges = _ranges(scenario, person, rng)
    run.frames = _frames(scenario, rng)
    steps = np.arange(0.0, scenario.duration, 1.0 / scenario.truth_rate)
    for t in steps:
        x, y = person.tag(t)
        h = person.heading()
        run.truth.append((START_STAMP + t, x, y, float(np.arctan2(h[1], h[0]))))
    return run


def _ranges(scenario: Scenario, person: Person, rng: np.random.Generator) -> list[RangeMeasurement]:
    names = sorted(scenario.anchors)
    ranges = []
    for k, t in enumerate(np.arange(0.0, scenario.duration, 1.0 / scenario.ranging_rate)):
        anchor_id = names[k % len(names)]
        tag = np.array([*person.tag(t), scenario.tag_height])
        distance = np.linalg.norm(tag - np.asarray(scenario.anchors[anchor_id]))
        distance += rng.normal(0.0, scenario.range_sigma)
        if rng.random() < scenario.outlier_probability:
            distance += rng.uniform(0.5, scenario.outlier_max)
        ranges.append(RangeMeasurement(START_STAMP + t, anchor_id, float(abs(distance)),
                                       scenario.range_sigma**2))
    return ranges


def _frames(scenario: Scenario, rng: np.random.Generator) -> list[tuple[float, list[Box]]]:
    camera = scenario.camera()
    frames = []
    for t in np.arange(0.0, scenario.duration, 1.0 / scenario.camera_rate):
        boxes = [box for person in scenario.people
                 if (box := _person_box(scenario, camera, person, t, rng)) is not None]
        if rng.random() < scenario.false_positive_probability:
            boxes.append(_clutter_box(rng))
        frames.append((START_STAMP + t, boxes))
    return frames


def _person_box(scenario: Scenario, camera: CameraModel, person: Person, t: float,
                rng: np.random.Generator) -> Box | None:
    """The detector's box of a person, or None when missed or not fully in view."""
    if not person.start_time <= t <= person.start_time + person.duration:
        return None
    centre = np.array([*person.body(t), scenario.body_centre_height])
    pixel, depth = camera.project(centre)
    if depth <= 0.0 or rng.random() < scenario.miss_probability:
        return None
    height = camera.focal_length * scenario.body_height / depth
    width = 0.4 * height
    u, v = camera.distort(pixel + rng.normal(0.0, scenario.pixel_sigma, 2))
    inside = (u - width / 2 >= 0 and u + width / 2 <= IMAGE_SIZE[0] and v - height / 2 >= 0
              and v + height / 2 <= IMAGE_SIZE[1])
    if not inside or height < scenario.min_box_height:
        return None
    return Box(float(u), float(v), float(width), float(height), float(rng.uniform(0.4, 1.0)))


def _clutter_box(rng: np.random.Generator) -> Box:
    height = rng.uniform(48.0, 200.0)
    return Box(float(rng.uniform(40, IMAGE_SIZE[0] - 40)), float(rng.uniform(100, 380)),
               float(0.4 * height), float(height), float(rng.uniform(0.1, 0.5)))
