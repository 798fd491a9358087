"""Seeded scenarios: ranges, detections and ground truth of people walking with radio tags.

The paper's experiment (Sec. V, Fig. 4): a hallway 2.5 m x 20 m with five anchors on the walls
and a camera at one end looking down it (image plane parallel to x); a person walks away from the
camera (Fig. 4b) or towards it (Fig. 4c), weaving a little, the tag in the right hand. Beyond the
paper: a tilted corner camera, a second (untagged) person with more clutter, and a public-transport
car with ten tagged passengers walking in and out under a ceiling camera. The scenario registry
is module `scenarios`.
Ranging is sequential over the anchors per tag, Gaussian noise plus positive multipath (NLOS)
outliers; detections are the projected body centres with pixel noise and lens distortion, misses
and false positives. The `crowd` scenario (module `crowd`) brings its own detector model: a
surveillance camera over a plaza, many untagged walkers, and boxes as a real detector gives them.
Each run also knows whose each box is (`SimulatedRun.identities`), kept beside the bag.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from people_detector.detections import Box

from ..filter.camera import CameraModel, look_at_orientation
from ..params import MAIN_CAMERA
from ..filter.tracker import RangeMeasurement
from .uwb import UwbErrors, draw_ranges

START_STAMP = 1_700_000_000.0
FALSE_POSITIVE = "false_positive"


@dataclass(frozen=True)
class Person:
    """A walker along a polyline, standing at its ends before and after; maybe with a tag.

    Present from `appear` to `vanish` (s after the scenario start; None: the whole run), walking
    from `start_time` at `speed` m/s, weaving sideways by `weave_amplitude` m, standing still at
    path point `index` for `seconds` for each (index, seconds) of `pauses`.
    """

    path: tuple[tuple[float, float], ...]
    tag_id: str | None = "tag_1"
    speed: float = 1.2
    start_time: float = 0.0
    appear: float = 0.0
    vanish: float | None = None
    weave_amplitude: float = 0.0
    weave_period: float = 6.0
    hand_offset: float = 0.15
    pauses: tuple[tuple[int, float], ...] = ()

    @property
    def walk_duration(self) -> float:
        """Seconds from the first to the last point of the path, pauses included."""
        return (float(np.sum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))) / self.speed
                + sum(seconds for _, seconds in self.pauses))

    def arrival(self, index: int) -> float:
        """Time (s after the scenario start) the person reaches path point `index`."""
        return (self.start_time + self._distance_to(index) / self.speed
                + sum(seconds for i, seconds in self.pauses if i < index))

    def _distance_to(self, index: int) -> float:
        """Path length (m) from the first point to point `index`."""
        return float(np.sum(np.linalg.norm(np.diff(self.path[:index + 1], axis=0), axis=1)))

    def _walked(self, t: float) -> float:
        """Distance (m) walked along the path by time t, standing still during the pauses."""
        elapsed = np.clip(t - self.start_time, 0.0, self.walk_duration)
        for index, seconds in sorted(self.pauses):
            reached = self._distance_to(index)
            if elapsed <= reached / self.speed:
                break
            if elapsed <= reached / self.speed + seconds:
                return reached
            elapsed -= seconds
        return elapsed * self.speed

    def present(self, t: float) -> bool:
        """Whether the person is in the scene at time t."""
        return self.appear <= t and (self.vanish is None or t <= self.vanish)

    def _segment(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Point on the path at time t, the unit heading there, and the distance walked."""
        walked = self._walked(t)
        points = np.asarray(self.path, dtype=float)
        last = len(points) - 2
        for index, (a, b) in enumerate(zip(points[:-1], points[1:])):
            length = float(np.linalg.norm(b - a))
            if walked <= length or index == last:
                heading = (b - a) / length
                return a + heading * min(walked, length), heading, walked
            walked -= length
        raise ValueError("a path needs at least two points")

    def body(self, t: float) -> np.ndarray:
        """Body centre (x, y) at time t."""
        point, heading, walked = self._segment(t)
        weave = self.weave_amplitude * np.sin(2 * np.pi * walked / self.speed / self.weave_period)
        return point + np.array([heading[1], -heading[0]]) * weave

    def tag(self, t: float) -> np.ndarray:
        """Tag (x, y) at time t: carried in the right hand, beside the body."""
        _, heading, _ = self._segment(t)
        return self.body(t) + self.hand_offset * np.array([heading[1], -heading[0]])

    def heading(self, t: float) -> float:
        """Walking direction (yaw, rad) at time t."""
        _, h, _ = self._segment(t)
        return float(np.arctan2(h[1], h[0]))


@dataclass(frozen=True)
class Scenario:
    """Everything fixed in a run: anchors, camera, the people, the noise figures."""

    name: str
    anchors: dict[str, tuple[float, float, float]]
    camera_position: tuple[float, float, float]
    camera_target: tuple[float, float, float]
    people: tuple[Person, ...]
    duration: float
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
    camera_measurement: str = "paper"
    camera_association: tuple[tuple[str, object], ...] = ()  # camera.* fusion settings of the scene
    extra_cameras: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...] = ()
    seed: int = 1
    image_size: tuple[int, int] = (640, 480)
    detector: Callable[["Scenario", np.random.Generator], "Frames"] | None = None
    uwb: UwbErrors | None = None  # range errors as real UWB has them (module uwb); None: the
    # white noise and outliers above, ranging round the anchors at ranging_rate

    @property
    def datasheet_sigma(self) -> float:
        """The range sigma (m) the radio's Ranges state, as the params' range_sigma."""
        return self.uwb.datasheet_sigma if self.uwb else self.range_sigma

    @property
    def tag_ids(self) -> tuple[str, ...]:
        """Ids of the tags carried in the scenario, in the order of the people."""
        return tuple(p.tag_id for p in self.people if p.tag_id)

    def cameras(self) -> list[tuple[str, tuple[float, float, float], np.ndarray]]:
        """(name, position, orientation quaternion x, y, z, w) of each camera, the main one first;
        a camera's optical frame id is `<name>_optical`."""
        poses = [(MAIN_CAMERA, self.camera_position, self.camera_target), *self.extra_cameras]
        return [(name, position, look_at_orientation(position, target))
                for name, position, target in poses]

    def camera(self, name: str = "camera") -> CameraModel:
        """Model of one of the scenario's cameras."""
        fx, fy, cx, cy = self.intrinsics
        _, position, orientation = next(c for c in self.cameras() if c[0] == name)
        return CameraModel.from_pose([fx, 0, cx, 0, fy, cy, 0, 0, 1], self.distortion, position,
                                     orientation)

    def person_label(self, index: int) -> str:
        """Whose box: the tag id of a tagged person, `person_<k>` (k = index + 1) of another."""
        return self.people[index].tag_id or f"person_{index + 1}"


# Detector output: frames (stamp s, boxes, optical frame id) and, per frame, whose each box is
# (a `Scenario.person_label`, `merged:<a>+<b>` for one box over several people, FALSE_POSITIVE).
Frames = tuple[list[tuple[float, list[Box], str]], list[tuple[str, ...]]]


@dataclass
class SimulatedRun:
    """The measurements and truth of one run, stamps in seconds of ROS time."""

    scenario: Scenario
    ranges: dict[str, list[RangeMeasurement]] = field(default_factory=dict)
    frames: list[tuple[float, list[Box], str]] = field(default_factory=list)
    identities: list[tuple[str, ...]] = field(default_factory=list)
    truth: dict[str, list[tuple[float, float, float, float]]] = field(default_factory=dict)
    range_biases: dict[str, dict[str, float]] = field(default_factory=dict)  # m, per tag, anchor


HALLWAY_ANCHORS = {
    "anchor_1": (0.0, 2.0, 2.2),
    "anchor_2": (2.5, 6.0, 2.2),
    "anchor_3": (0.0, 10.0, 2.2),
    "anchor_4": (2.5, 14.0, 2.2),
    "anchor_5": (0.0, 18.0, 2.2),
}
HALLWAY_NEAR, HALLWAY_FAR = (1.25, 1.5), (1.25, 18.5)


def _hallway_walker(direction: str, **options) -> Person:
    path = (HALLWAY_NEAR, HALLWAY_FAR) if direction == "away" else (HALLWAY_FAR, HALLWAY_NEAR)
    return Person(path=path, weave_amplitude=0.35, **options)


def hallway(direction: str, seed: int = 1) -> Scenario:
    """The paper's hallway: a person walking `away` from the camera (Fig. 4b) or `towards` it."""
    person = _hallway_walker(direction)
    return Scenario(name=f"hallway_{direction}", anchors=HALLWAY_ANCHORS,
                    camera_position=(1.25, -1.0, 1.4), camera_target=(1.25, 20.0, 1.4),
                    people=(person,), duration=person.walk_duration, seed=seed)


def hallway_tilted(seed: int = 1) -> Scenario:
    """The hallway seen by a corner camera high on the end wall, pitched 25 deg down, yawed 16."""
    person = _hallway_walker("away")
    return Scenario(name="hallway_tilted", anchors=HALLWAY_ANCHORS,
                    camera_position=(0.2, -1.0, 2.6), camera_target=(1.8, 4.5, 0.0),
                    people=(person,), duration=person.walk_duration, camera_measurement="pixel",
                    seed=seed)


def hallway_two_people(seed: int = 1) -> Scenario:
    """The tagged walker of Fig. 4b, an untagged person walking the other way, 10 % clutter."""
    tagged = _hallway_walker("away")
    other = Person(path=((2.0, 17.0), (0.6, 2.0)), tag_id=None, speed=1.0)
    return Scenario(name="hallway_two_people", anchors=HALLWAY_ANCHORS,
                    camera_position=(1.25, -1.0, 1.4), camera_target=(1.25, 20.0, 1.4),
                    people=(tagged, other), duration=tagged.walk_duration,
                    false_positive_probability=0.10, camera_measurement="pixel", seed=seed)


CAR_ANCHORS = {
    "anchor_1": (0.0, 1.0, 2.0), "anchor_2": (2.6, 3.0, 2.0), "anchor_3": (0.0, 5.0, 2.0),
    "anchor_4": (2.6, 7.0, 2.0), "anchor_5": (0.0, 9.0, 2.0), "anchor_6": (2.6, 11.0, 2.0),
}
CAR_DOORS = ((0.3, 3.0), (0.3, 9.0))


def car(seed: int = 1) -> Scenario:
    """A public-transport car 2.6 m x 12 m: ten tagged passengers walk in and out by two doors
    under a ceiling camera at one end looking down the aisle; clutter detections."""
    rng = np.random.default_rng(1000 + seed)
    people = []
    for k in range(10):
        door = np.array(CAR_DOORS[k % 2])
        seat = (float(rng.choice([0.6, 2.0])), float(rng.uniform(2.0, 11.0)))
        aisle_in, aisle_seat = (1.3, float(door[1])), (1.3, seat[1])
        start = float(rng.uniform(0.0, 14.0))
        boarding = k < 6
        path = ((tuple(door), aisle_in, aisle_seat, seat) if boarding
                else (seat, aisle_seat, aisle_in, tuple(door)))
        walker = Person(path=path, tag_id=f"tag_{k + 1}", speed=float(rng.uniform(0.8, 1.3)),
                        start_time=start, appear=start if boarding else 0.0)
        if not boarding:
            walker = replace(walker, vanish=start + walker.walk_duration)
        people.append(walker)
    return Scenario(name="car", anchors=CAR_ANCHORS, camera_position=(1.3, -0.2, 2.4),
                    camera_target=(1.3, 6.0, 0.0), people=tuple(people), duration=24.0,
                    intrinsics=(400.0, 400.0, 320.0, 240.0), false_positive_probability=0.10,
                    camera_measurement="pixel", seed=seed)


def hallway_two_cameras(seed: int = 1) -> Scenario:
    """The walk of Fig. 4b seen by the paper's camera and a second one at the far end."""
    person = _hallway_walker("away")
    return Scenario(name="hallway_two_cameras", anchors=HALLWAY_ANCHORS,
                    camera_position=(1.25, -1.0, 1.4), camera_target=(1.25, 20.0, 1.4),
                    extra_cameras=(("far_camera", (1.25, 21.0, 1.4), (1.25, 0.0, 1.4)),),
                    people=(person,), duration=person.walk_duration, camera_measurement="pixel",
                    seed=seed)


def simulate(scenario: Scenario) -> SimulatedRun:
    """Draw one seeded run of the scenario."""
    rng = np.random.default_rng(scenario.seed)
    run = SimulatedRun(scenario)
    for person in scenario.people:
        if person.tag_id and scenario.uwb:
            run.ranges[person.tag_id], run.range_biases[person.tag_id] = draw_ranges(
                scenario.uwb, scenario.anchors, person, scenario.tag_height, scenario.duration,
                START_STAMP, rng)
        elif person.tag_id:
            run.ranges[person.tag_id] = _ranges(scenario, person, rng)
    run.frames, run.identities = (scenario.detector or _frames)(scenario, rng)
    for person in scenario.people:
        if person.tag_id:
            run.truth[person.tag_id] = [
                (START_STAMP + t, *person.tag(t), person.heading(t))
                for t in np.arange(0.0, scenario.duration, 1.0 / scenario.truth_rate)
                if person.present(t)]
    return run


def _ranges(scenario: Scenario, person: Person, rng: np.random.Generator) -> list[RangeMeasurement]:
    names = sorted(scenario.anchors)
    ranges = []
    for k, t in enumerate(np.arange(0.0, scenario.duration, 1.0 / scenario.ranging_rate)):
        if not person.present(t):
            continue
        anchor_id = names[k % len(names)]
        tag = np.array([*person.tag(t), scenario.tag_height])
        distance = np.linalg.norm(tag - np.asarray(scenario.anchors[anchor_id]))
        distance += rng.normal(0.0, scenario.range_sigma)
        if rng.random() < scenario.outlier_probability:
            distance += rng.uniform(0.5, scenario.outlier_max)
        ranges.append(RangeMeasurement(START_STAMP + t, anchor_id, float(abs(distance)),
                                       scenario.range_sigma**2))
    return ranges


def _frames(scenario: Scenario, rng: np.random.Generator) -> Frames:
    """The simple detector model: independent misses, pixel noise, random clutter boxes."""
    frames, identities = [], []
    for name, _, _ in scenario.cameras():
        camera = scenario.camera(name)
        for t in np.arange(0.0, scenario.duration, 1.0 / scenario.camera_rate):
            seen = [(box, scenario.person_label(k)) for k, person in enumerate(scenario.people)
                    if (box := _person_box(scenario, camera, person, t, rng)) is not None]
            if rng.random() < scenario.false_positive_probability:
                seen.append((_clutter_box(rng, scenario.image_size[0]), FALSE_POSITIVE))
            frames.append((START_STAMP + t, [box for box, _ in seen], f"{name}_optical"))
            identities.append(tuple(label for _, label in seen))
    return frames, identities


def _person_box(scenario: Scenario, camera: CameraModel, person: Person, t: float,
                rng: np.random.Generator) -> Box | None:
    """The detector's box of a person, or None when absent, missed or not fully in view."""
    if not person.present(t):
        return None
    centre = np.array([*person.body(t), scenario.body_centre_height])
    pixel, depth = camera.project(centre)
    if depth <= 0.0 or rng.random() < scenario.miss_probability:
        return None
    height = camera.focal_length * scenario.body_height / depth
    width = 0.4 * height
    u, v = camera.distort(pixel + rng.normal(0.0, scenario.pixel_sigma, 2))
    image_width, image_height = scenario.image_size
    inside = (u - width / 2 >= 0 and u + width / 2 <= image_width and v - height / 2 >= 0
              and v + height / 2 <= image_height)
    if not inside or height < scenario.min_box_height:
        return None
    return Box(float(u), float(v), float(width), float(height), float(rng.uniform(0.4, 1.0)))


def _clutter_box(rng: np.random.Generator, image_width: int) -> Box:
    height = rng.uniform(48.0, 200.0)
    return Box(float(rng.uniform(40, image_width - 40)), float(rng.uniform(100, 380)),
               float(0.4 * height), float(height), float(rng.uniform(0.1, 0.5)))
