"""The `tram_stop` scenario: a tram car at a platform, passengers alighting and boarding through
its doors, tagged people on the platform beside it who never board (issue 14).

The car is 2.65 m x 30 m (x 0..2.65, y 0..30), the platform along its x = 0 side (x -4..0), four
doors 1.3 m wide in that wall (centres y 3.75, 11.25, 18.75, 26.25), open from 8 s for 30-60 s
(seeded). Eight anchors inside the car, 2.3 m high, alternating between the walls. Cameras, all
inside: one on the ceiling at the front end looking down the aisle and one on the ceiling
over each door looking out and down through it; the car's walls hide the platform except through an open door. Boxes
come from the crowd scenario's detector model (bursty misses, occlusion and merged boxes where
people pass in the doors, box errors in box heights, clutter). The people (seeded, 34-55 tags):
passengers who alight in the first seconds the doors are open, passengers who wait on the
platform 0.3-2 m from the car wall beside a door and board, people who wait there and never
board, people walking along the car 0.3-2 m from its wall, passengers inside who stay (some
standing 0.3-0.9 m from the door), and a few untagged people among them. Distances are the
tag's (in the hand, 0.15 m beside the body). The truth of inside/outside follows from the tags'
true positions and the `car` zone, which `simulate` writes into the params with the platform.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from ..filter.camera import CameraModel
from .crowd import DetectorModel, true_boxes, _true_box
from .simulation import Person, Scenario

CAR_WIDTH, CAR_LENGTH = 2.65, 30.0
PLATFORM_WIDTH = 4.0
DOORS_Y = (3.75, 11.25, 18.75, 26.25)
DOOR_WIDTH = 1.3
DOORS_OPEN_AT = 8.0
HAND = 0.15  # m, the tag beside the body
AISLE_X = CAR_WIDTH / 2
SEAT_X = (0.6, CAR_WIDTH - 0.6)
TRAM_ANCHORS = {f"anchor_{k + 1}": (0.05 if k % 2 == 0 else CAR_WIDTH - 0.05, 1.0 + 4.0 * k, 2.3)
                for k in range(8)}
DOOR_STEP = 0.5  # m: depth of a door zone, the platform strip in front of the opening
ZONES = {"car": [0.0, 0.0, CAR_WIDTH, 0.0, CAR_WIDTH, CAR_LENGTH, 0.0, CAR_LENGTH],
         "platform": [-PLATFORM_WIDTH, 0.0, 0.0, 0.0, 0.0, CAR_LENGTH, -PLATFORM_WIDTH, CAR_LENGTH],
         **{f"door_{k + 1}": [-DOOR_STEP, y - DOOR_WIDTH / 2, 0.0, y - DOOR_WIDTH / 2,
                              0.0, y + DOOR_WIDTH / 2, -DOOR_STEP, y + DOOR_WIDTH / 2]
            for k, y in enumerate(DOORS_Y)}}
INTERIOR = ("car",)
DOORS = tuple(f"door_{k + 1}" for k in range(len(DOORS_Y)))  # their edges on the car wall
INTRINSICS = (320.0, 320.0, 320.0, 240.0)  # a wide-angle 640 x 480 camera (90 deg across)


@dataclass(frozen=True)
class Walker(Person):
    """A Person whose position along its path is interpolated from precomputed knots (the same
    motion, pauses included; fast enough for 50 people x 6 cameras)."""

    @cached_property
    def _knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        points = np.asarray(self.path, dtype=float)
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
        pauses = dict(self.pauses)
        times, walked, t = [], [], self.start_time
        for index, distance in enumerate(cumulative):
            if index:
                t += lengths[index - 1] / self.speed
            times.append(t)
            walked.append(distance)
            if pauses.get(index):
                t += pauses[index]
                times.append(t)
                walked.append(distance)
        return points, cumulative, np.array(times), np.array(walked)

    def _walked(self, t: float) -> float:
        _, _, times, walked = self._knots
        return float(np.interp(t, times, walked))

    def _segment(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        points, cumulative, _, _ = self._knots
        walked = self._walked(t)
        index = min(max(int(np.searchsorted(cumulative, walked, side="left")) - 1, 0),
                    len(points) - 2)
        a, b = points[index], points[index + 1]
        heading = (b - a) / (cumulative[index + 1] - cumulative[index])
        return a + heading * (walked - cumulative[index]), heading, walked


@dataclass(frozen=True)
class TramDetector(DetectorModel):
    """The crowd detector model behind the car's walls: from a camera inside, a person on the
    platform is seen only through a door while it is open (the line of sight crosses the wall
    within the opening, less half a body's width)."""

    open_from: float = DOORS_OPEN_AT
    open_until: float = DOORS_OPEN_AT + 30.0

    def _in_view(self, scenario: Scenario, camera: CameraModel, t: float) -> dict:
        """The crowd detector's people in view, less those the car's walls hide."""
        centre = (-camera.R.T @ camera.t)[:2]
        return {k: box for k, box in true_boxes(scenario, camera, t).items()
                if self.visible(centre, scenario.people[k].body(t), t)}

    def visible(self, camera_xy: np.ndarray, person_xy: np.ndarray, t: float) -> bool:
        """Whether a person at a floor point is seen from a camera inside the car at time t."""
        if person_xy[0] >= 0.0:
            return True
        if not self.open_from <= t <= self.open_until:
            return False
        crossing = camera_xy[1] + (person_xy[1] - camera_xy[1]) * (
            (0.0 - camera_xy[0]) / (person_xy[0] - camera_xy[0]))
        return any(abs(crossing - y) < DOOR_WIDTH / 2 - 0.2 for y in DOORS_Y)

    def _spots(self, scenario: Scenario, camera: CameraModel, rng: np.random.Generator) -> list:
        """Clutter spots on the car's floor in view of the camera."""
        spots = []
        for _ in range(1000):
            if len(spots) == self.false_spots:
                break
            ground = np.array([rng.uniform(0.2, CAR_WIDTH - 0.2), rng.uniform(0.2, CAR_LENGTH - 0.2)])
            true = _true_box(scenario, camera, ground)
            if true is not None:
                box = true.box
                spots.append(replace(box, width=box.width * rng.uniform(0.8, 1.3),
                                     height=box.height * rng.uniform(0.8, 1.2)))
        return spots


def tram_stop(seed: int = 1) -> Scenario:
    """The `tram_stop` scenario of a seed."""
    rng = np.random.default_rng(3000 + seed)
    open_until = DOORS_OPEN_AT + float(rng.uniform(30.0, 60.0))
    duration = open_until + 6.0
    people: list[Person] = []
    counts = {"alight": rng.integers(6, 11), "board": rng.integers(8, 14),
              "wait": rng.integers(8, 13), "walk": rng.integers(4, 8), "stay": rng.integers(8, 14)}
    for _ in range(counts["alight"]):
        people.append(_alighting(rng, duration))
    for _ in range(counts["board"]):
        people.append(_boarding(rng, open_until))
    for _ in range(counts["wait"]):
        people.append(_waiting(rng, duration))
    for _ in range(counts["walk"]):
        people.append(_walking(rng, duration))
    for _ in range(counts["stay"]):
        people.append(_staying(rng, duration))
    untagged = [replace(_boarding(rng, open_until), tag_id=None),
                replace(_boarding(rng, open_until), tag_id=None),
                replace(_waiting(rng, duration), tag_id=None),
                replace(_alighting(rng, duration), tag_id=None)]
    tagged = [replace(p, tag_id=f"tag_{k + 1}") for k, p in enumerate(people)]
    cameras = tuple((f"door_{k + 1}", (2.0, y, 2.35), (-1.5, y, 0.0)) for k, y in enumerate(DOORS_Y))
    detector = TramDetector(open_from=DOORS_OPEN_AT, open_until=open_until)
    return Scenario(name="tram_stop", anchors=TRAM_ANCHORS, camera_position=(AISLE_X, 0.3, 2.4),
                    camera_target=(AISLE_X, 9.0, 0.0), extra_cameras=cameras,
                    people=(*tagged, *untagged), duration=duration, intrinsics=INTRINSICS,
                    camera_rate=10.0, camera_measurement="pixel",
                    camera_association=(("track_confirm_frames", 5), ("ambiguity_chi2", 6.0),
                                        ("box_centre_height", Scenario.body_height / 2),
                                        ("box_centre_bias",
                                         [float(b) for b in detector.centre_bias]),
                                        ("sigma_pixels", 4.0)),
                    detector=detector, seed=seed)


def registration_params() -> dict:
    """The registration.* params of the scene: its zones, which one is the interior and which
    are the doors."""
    return {"zones": {name: [float(v) for v in polygon] for name, polygon in ZONES.items()},
            "interior": list(INTERIOR), "doors": list(DOORS)}


def _door(rng: np.random.Generator, y: float | None = None) -> float:
    """A door's centre y: the nearest to y (sometimes the next one), or a random one."""
    if y is None:
        return float(rng.choice(DOORS_Y))
    order = sorted(DOORS_Y, key=lambda d: abs(d - y))
    return float(order[1] if rng.random() < 0.2 else order[0])


def _seat(rng: np.random.Generator) -> tuple[float, float]:
    return float(rng.choice(SEAT_X)), float(rng.uniform(1.0, CAR_LENGTH - 1.0))


def _platform_x(rng: np.random.Generator, low: float = 0.3, high: float = 2.0) -> float:
    """Body x of a person whose tag is `low`..`high` m (+ up to 0.3 m) from the car wall."""
    return -(float(rng.uniform(low, high)) + HAND)


def _alighting(rng: np.random.Generator, duration: float) -> Person:
    """Seated or standing inside, walks out through a door in the first 12 s it is open, walks off
    along the platform and leaves the scene."""
    seat = _seat(rng)
    door = _door(rng, seat[1])
    away = (-float(rng.uniform(2.8, 3.7)), float(np.clip(door + rng.uniform(-6, 6), 0.5, 29.5)))
    path = (seat, (AISLE_X, seat[1]), (AISLE_X, door), (0.5, door), (-0.8, door), away,
            (away[0], float(rng.choice([-3.0, CAR_LENGTH + 3.0]))))
    start = DOORS_OPEN_AT + float(rng.uniform(0.5, 10.0)) - _length(path[:4]) / 1.1
    person = Walker(path=path, speed=float(rng.uniform(0.9, 1.3)), start_time=max(start, 0.5))
    return replace(person, vanish=min(person.start_time + person.walk_duration, duration))


def _boarding(rng: np.random.Generator, open_until: float) -> Person:
    """Comes onto the platform, waits 0.3-2 m from the car wall beside a door, boards once the
    alighting passengers are out, and takes a seat or a standing place."""
    door = _door(rng)
    side = rng.choice([-1.0, 1.0])
    wait = (_platform_x(rng), float(door + side * rng.uniform(0.9, 2.2)))
    seat = _seat(rng) if rng.random() < 0.7 else (float(rng.uniform(0.4, 2.2)),
                                                  float(door + rng.uniform(-2.0, 2.0)))
    come = (-float(rng.uniform(3.0, 3.8)), float(np.clip(wait[1] + rng.uniform(-8, 8), 0.5, 29.5)))
    path = (come, wait, (-0.7, door), (0.6, door), (AISLE_X, door), (AISLE_X, seat[1]), seat)
    speed = float(rng.uniform(0.8, 1.2))
    appear = float(rng.uniform(0.0, DOORS_OPEN_AT - 1.0))
    board = DOORS_OPEN_AT + float(rng.uniform(10.0, max(open_until - DOORS_OPEN_AT - 10.0, 11.0)))
    person = Walker(path=path, speed=speed, start_time=appear, appear=appear)
    return replace(person, pauses=((1, max(board - person.arrival(1), 0.5)),))


def _waiting(rng: np.random.Generator, duration: float) -> Person:
    """Stands on the platform 0.3-2 m from the car wall (half of them beside a door), shifting
    from foot to foot, the whole run; never boards."""
    x = _platform_x(rng)
    y = (float(_door(rng) + rng.uniform(-1.6, 1.6)) if rng.random() < 0.5
         else float(rng.uniform(0.5, CAR_LENGTH - 0.5)))
    return _fidget(rng, (x, y), duration)


def _walking(rng: np.random.Generator, duration: float) -> Person:
    """Walks along the whole car 0.3-2 m from its wall, never boards."""
    x = _platform_x(rng)
    ends = [(x, -3.0), (x, CAR_LENGTH + 3.0)]
    if rng.random() < 0.5:
        ends.reverse()
    speed = float(rng.uniform(0.9, 1.4))
    start = float(rng.uniform(0.0, max(duration - 36.0 / speed, 1.0)))
    person = Walker(path=tuple(ends), speed=speed, start_time=start, appear=start)
    return replace(person, vanish=min(start + person.walk_duration, duration))


def _staying(rng: np.random.Generator, duration: float) -> Person:
    """Stays aboard: seated, or standing 0.3-0.9 m inside from a door (a third of them)."""
    if rng.random() < 1 / 3:
        spot = (float(rng.uniform(0.3, 0.9)) + HAND, float(_door(rng) + rng.uniform(-1.2, 1.2)))
    else:
        spot = _seat(rng)
    return _fidget(rng, spot, duration)


def _fidget(rng: np.random.Generator, spot: tuple[float, float], duration: float) -> Person:
    """Standing at a spot the whole run, stepping 0.1-0.25 m along y and back now and then."""
    step = float(rng.uniform(0.1, 0.25))
    x, y = spot
    path = ((x, y), (x, y + step), (x, y), (x, y + step), (x, y))
    stands = rng.uniform(4.0, 15.0, 4)
    pauses = tuple((k, float(s)) for k, s in enumerate(stands))
    return Walker(path=path, speed=0.3, start_time=0.0, pauses=pauses)


def _length(path) -> float:
    return float(np.sum(np.linalg.norm(np.diff(np.asarray(path, dtype=float), axis=0), axis=1)))
