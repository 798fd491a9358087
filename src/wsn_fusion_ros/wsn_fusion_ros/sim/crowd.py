"""The `crowd` scenario: one tagged walker among untagged ones under a surveillance camera, and
detections as a real detector gives them (DESIGN.md §7b).

A plaza 15 m x 8 m (x 0..15, y 0..8) with eight anchors around it 2.5 m high, watched by a camera
7 m high, 7.5 m before the near edge, pitched 20 deg down; 480 x 360 px at f = 420 px, so people
are 40-80 px tall (median about 50 px). The tagged person crosses the plaza five times and stops once to talk; eleven
untagged people are timed around that walk (seeded): one walks beside the tagged person, one
overtakes, one stops to talk, two cross between the tagged person and the camera, one behind,
five wander. `DetectorModel` turns the people into boxes: bursty misses, occlusion by nearer people
(missed or merged into one box), box errors in units of the box height, fixed clutter spots.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from people_detector.detections import Box

from ..filter.camera import CameraModel
from .simulation import FALSE_POSITIVE, START_STAMP, Frames, Person, Scenario

CROWD_ANCHORS = {
    "anchor_1": (0.0, 0.0, 2.5), "anchor_2": (7.5, 0.0, 2.5), "anchor_3": (15.0, 0.0, 2.5),
    "anchor_4": (15.0, 4.0, 2.5), "anchor_5": (15.0, 8.0, 2.5), "anchor_6": (7.5, 8.0, 2.5),
    "anchor_7": (0.0, 8.0, 2.5), "anchor_8": (0.0, 4.0, 2.5),
}
CROWD_CAMERA_POSITION = (7.5, -7.5, 7.0)
CROWD_CAMERA_PITCH_DEG = 20.0
CROWD_INTRINSICS = (420.0, 420.0, 240.0, 180.0)
CROWD_IMAGE_SIZE = (480, 360)
CROWD_CAMERA_RATE_HZ = 10.0
WANDERERS = 5


@dataclass(frozen=True)
class TrueBox:
    """Where a person is in the image: the head-to-feet box (px) and its depth (m)."""

    box: Box
    depth: float


@dataclass(frozen=True)
class DetectorModel:
    """A real detector's boxes (DESIGN.md §7b), frame by frame: the `Scenario.detector` of `crowd`.

    Misses: a two-state Markov chain per person (P(hit -> miss) `miss_start`, P(miss -> hit)
    `miss_end` per frame), and occlusion: a person whose true box a nearer person's covers by a
    fraction c is merged with that person into one box with probability `merge_probability` once
    c >= `merge_cover`, else missed when c >= `hidden_cover`, else missed with probability c.
    Box errors in units of the true box height h, AR(1) over frames (`error_correlation`): centre
    offset mean `centre_bias`, sd `centre_sd` (horizontal, vertical; + is right, down), height ratio
    mean `height_ratio`, sd `height_ratio_sd`; width `aspect` x height. Scores 0.3..1, lower when
    occluded. Clutter: `false_spots` fixed spots (seeded, person-sized boxes on the ground in view),
    `false_per_frame` boxes per frame in all, each spot on for `false_run_frames` frames on average.
    """

    miss_start: float = 0.10
    miss_end: float = 0.30
    merge_cover: float = 0.3
    hidden_cover: float = 0.6
    merge_probability: float = 0.3
    centre_bias: tuple[float, float] = (-0.04, 0.06)
    centre_sd: tuple[float, float] = (0.06, 0.07)
    height_ratio: float = 1.04
    height_ratio_sd: float = 0.14
    aspect: float = 0.41
    error_correlation: float = 0.5
    false_spots: int = 4
    false_per_frame: float = 0.21
    false_run_frames: float = 3.0

    def __call__(self, scenario: Scenario, rng: np.random.Generator) -> Frames:
        """Frames and identities of every camera of the scenario at its camera rate."""
        frames, identities = [], []
        for name, _, _ in scenario.cameras():
            camera = scenario.camera(name)
            spots = self._spots(scenario, camera, rng)
            missing = np.zeros(len(scenario.people), dtype=bool)
            errors = rng.normal(size=(len(scenario.people), 3))
            spot_on = np.zeros(len(spots), dtype=bool)
            for t in np.arange(0.0, scenario.duration, 1.0 / scenario.camera_rate):
                missing = _markov_step(missing, self.miss_start, self.miss_end, rng)
                errors = (self.error_correlation * errors + np.sqrt(1 - self.error_correlation**2)
                          * rng.normal(size=errors.shape))
                spot_on = _markov_step(spot_on, *self._spot_rates(len(spots)), rng)
                seen = self._people_boxes(scenario, camera, t, missing, errors, rng)
                seen += [(_spot_box(spot, rng), FALSE_POSITIVE)
                         for spot, on in zip(spots, spot_on) if on]
                seen.sort(key=lambda item: -item[0].score)
                frames.append((START_STAMP + t, [box for box, _ in seen], f"{name}_optical"))
                identities.append(tuple(label for _, label in seen))
        return frames, identities

    def _in_view(self, scenario: Scenario, camera: CameraModel, t: float) -> dict[int, TrueBox]:
        """The true boxes of the people the camera can see at time t (all fully in the frame)."""
        return true_boxes(scenario, camera, t)

    def _people_boxes(self, scenario: Scenario, camera: CameraModel, t: float,
                      missing: np.ndarray, errors: np.ndarray,
                      rng: np.random.Generator) -> list[tuple[Box, str]]:
        """The boxes of the people in view at time t, each with its identity label."""
        truth = self._in_view(scenario, camera, t)
        seen = []
        for members, cover in self._groups(truth, rng):
            if missing[members[0]] or (len(members) == 1 and rng.random() < cover):
                continue
            boxes = [self._measured(truth[k].box, errors[k]) for k in members]
            score = 0.3 + 0.7 * rng.beta(5.0, 2.0) * (1.0 - 0.5 * cover)
            label = "+".join(scenario.person_label(k) for k in members)
            seen.append((_clip(_union(boxes, score), scenario.image_size),
                         label if len(members) == 1 else f"merged:{label}"))
        return seen

    def _groups(self, truth: dict[int, TrueBox],
                rng: np.random.Generator) -> list[tuple[list[int], float]]:
        """People seen as one box each (nearest member first) and the leader's covered fraction;
        the hidden ones left out."""
        leader_of: dict[int, int] = {}
        groups: dict[int, tuple[list[int], float]] = {}
        for k in sorted(truth, key=lambda k: truth[k].depth):
            cover, occluder = max(((_covered(truth[k].box, truth[i].box), i) for i in leader_of),
                                  default=(0.0, -1))
            if cover >= self.merge_cover and rng.random() < self.merge_probability:
                leader_of[k] = leader_of[occluder]
                groups[leader_of[k]][0].append(k)
            elif cover < self.hidden_cover:
                leader_of[k] = k
                groups[k] = ([k], cover)
        return list(groups.values())

    def _measured(self, true: Box, error: np.ndarray) -> Box:
        """The detector's box of a person: true box plus errors (standard normal `error`)."""
        h = true.height
        height = h * max(0.5, self.height_ratio + self.height_ratio_sd * error[2])
        return Box(true.u + h * (self.centre_bias[0] + self.centre_sd[0] * error[0]),
                   true.v + h * (self.centre_bias[1] + self.centre_sd[1] * error[1]),
                   self.aspect * height, height)

    def _spot_rates(self, count: int) -> tuple[float, float]:
        """(P(off -> on), P(on -> off)) per frame of one clutter spot."""
        on_share = self.false_per_frame / count
        off = 1.0 / self.false_run_frames
        return on_share * off / (1.0 - on_share), off

    def _spots(self, scenario: Scenario, camera: CameraModel, rng: np.random.Generator) -> list[Box]:
        """Fixed clutter spots: person-sized boxes at random ground points (m) in view."""
        spots: list[Box] = []
        while len(spots) < self.false_spots:
            x, y = rng.uniform(-2.0, 17.0), rng.uniform(0.0, 12.0)
            true = _true_box(scenario, camera, np.array([x, y]))
            if true is not None:
                spots.append(Box(true.box.u, true.box.v, true.box.width * rng.uniform(0.8, 1.3),
                                 true.box.height * rng.uniform(0.8, 1.2)))
        return spots


def true_boxes(scenario: Scenario, camera: CameraModel, t: float) -> dict[int, TrueBox]:
    """{index in `scenario.people`: true box} of the people present and fully in view at time t."""
    boxes = {}
    for k, person in enumerate(scenario.people):
        if person.present(t) and (true := _true_box(scenario, camera, person.body(t))) is not None:
            boxes[k] = true
    return boxes


def _true_box(scenario: Scenario, camera: CameraModel, ground: np.ndarray) -> TrueBox | None:
    """Head-to-feet box (width 0.41 x height) of a person standing at a ground point (x, y in m),
    or None when behind the camera or not fully in the image."""
    feet, head = (np.array([*ground, z]) for z in (0.0, scenario.body_height))
    (feet_px, feet_depth), (head_px, head_depth) = camera.project(feet), camera.project(head)
    if min(feet_depth, head_depth) <= 0.0:
        return None
    (u_feet, v_feet), (u_head, v_head) = camera.distort(feet_px), camera.distort(head_px)
    height = v_feet - v_head
    box = Box(0.5 * (u_feet + u_head), 0.5 * (v_feet + v_head), 0.41 * height, height)
    return TrueBox(box, 0.5 * (feet_depth + head_depth)) if _inside(box, scenario.image_size) else None


def _markov_step(state: np.ndarray, p_on: float, p_off: float,
                 rng: np.random.Generator) -> np.ndarray:
    """One frame of independent two-state chains: off -> on with p_on, on -> off with p_off."""
    draw = rng.random(state.shape)
    return np.where(state, draw >= p_off, draw < p_on)


def _covered(box: Box, nearer: Box) -> float:
    """Fraction of `box`'s area covered by `nearer`."""
    (a_left, a_top), (b_left, b_top) = box.corner, nearer.corner
    dx = min(a_left + box.width, b_left + nearer.width) - max(a_left, b_left)
    dy = min(a_top + box.height, b_top + nearer.height) - max(a_top, b_top)
    return max(dx, 0.0) * max(dy, 0.0) / (box.width * box.height)


def _union(boxes: list[Box], score: float) -> Box:
    """The smallest box around all `boxes`, with the given score."""
    left = min(b.u - b.width / 2 for b in boxes)
    right = max(b.u + b.width / 2 for b in boxes)
    top = min(b.v - b.height / 2 for b in boxes)
    bottom = max(b.v + b.height / 2 for b in boxes)
    return Box.from_corner(float(left), float(top), float(right - left), float(bottom - top),
                           float(score))


def _inside(box: Box, image_size: tuple[int, int]) -> bool:
    """Whether a box lies fully in the image (width, height px)."""
    return (box.u - box.width / 2 >= 0.0 and box.v - box.height / 2 >= 0.0
            and box.u + box.width / 2 <= image_size[0] and box.v + box.height / 2 <= image_size[1])


def _clip(box: Box, image_size: tuple[int, int]) -> Box:
    """The part of a box inside the image (width, height px)."""
    if _inside(box, image_size):
        return box
    left, top = max(box.u - box.width / 2, 0.0), max(box.v - box.height / 2, 0.0)
    right = min(box.u + box.width / 2, float(image_size[0]))
    bottom = min(box.v + box.height / 2, float(image_size[1]))
    return Box.from_corner(left, top, right - left, bottom - top, box.score)


def _spot_box(spot: Box, rng: np.random.Generator) -> Box:
    """A clutter box at its spot this frame: 3 % (of its height) jitter, a low score."""
    du, dv = rng.normal(0.0, 0.03 * spot.height, 2)
    return Box(spot.u + float(du), spot.v + float(dv), spot.width, spot.height,
               float(0.3 + 0.4 * rng.beta(1.5, 3.0)))


# ---- the people ---------------------------------------------------------------------------------

def crowd(seed: int = 1) -> Scenario:
    """The `crowd` scenario of a seed: the tagged walk and the untagged people timed around it."""
    rng = np.random.default_rng(2000 + seed)
    tagged = _tagged_walk(rng)
    cross_times = _spread_times(tagged, 3, rng)
    others = (_companion(tagged, rng), _overtaker(tagged, rng), _talker(tagged, rng),
              _crosser(tagged, cross_times[0], True, rng),
              _crosser(tagged, cross_times[1], True, rng),
              _crosser(tagged, cross_times[2], False, rng),
              *(_wanderer(tagged, rng) for _ in range(WANDERERS)))
    x, y, z = CROWD_CAMERA_POSITION
    reach = z / np.tan(np.radians(CROWD_CAMERA_PITCH_DEG))
    return Scenario(name="crowd", anchors=CROWD_ANCHORS, camera_position=CROWD_CAMERA_POSITION,
                    camera_target=(x, y + float(reach), 0.0), people=(tagged, *others),
                    duration=tagged.start_time + tagged.walk_duration + 1.0,
                    intrinsics=CROWD_INTRINSICS, image_size=CROWD_IMAGE_SIZE,
                    camera_rate=CROWD_CAMERA_RATE_HZ, camera_measurement="pixel",
                    camera_association=_camera_settings(DetectorModel()),
                    detector=DetectorModel(), seed=seed)


def _camera_settings(detector: DetectorModel) -> tuple[tuple[str, object], ...]:
    """The camera.* fusion settings of the scene (README, crowd results): association over time
    (image tracks, no update on an ambiguous frame, a track's boxes used before it is bound when
    they sit close to the radio's estimate), and the detector's boxes as they are: centred
    between head and feet, less the detector's mean centre offset, and as sigma_pixels the
    centre error of a 50 px person (0.06-0.07 of the box height, DESIGN.md §7b) grown by
    sqrt((1 + rho) / (1 - rho)) for its correlation rho from frame to frame: the filter takes
    each frame's error as new, so it must not count correlated frames as independent ones."""
    rho = detector.error_correlation
    sigma = 50.0 * float(np.mean(detector.centre_sd)) * float(np.sqrt((1 + rho) / (1 - rho)))
    return (("track_confirm_frames", 3), ("ambiguity_chi2", 6.0), ("track_unbound_chi2", 0.5),
            ("box_centre_height", Scenario.body_height / 2),
            ("box_centre_bias", [float(b) for b in detector.centre_bias]),
            ("sigma_pixels", round(sigma, 1)))


def _tagged_walk(rng: np.random.Generator) -> Person:
    """Five crossings of the plaza between its left and right sides, a 3-4 s stop in the third."""
    left_first = rng.random() < 0.5
    corners = [np.array([rng.uniform(1.5, 3.0) if (k % 2 == 0) == left_first
                         else rng.uniform(12.0, 13.5), rng.uniform(1.5, 6.5)]) for k in range(6)]
    stop = corners[2] + rng.uniform(0.35, 0.65) * (corners[3] - corners[2])
    path = (*corners[:3], stop, *corners[3:])
    return Person(path=tuple((float(x), float(y)) for x, y in path), tag_id="tag_1",
                  speed=float(rng.uniform(1.1, 1.3)), start_time=1.0, weave_amplitude=0.08,
                  pauses=((3, float(rng.uniform(3.0, 4.0))),))


def _companion(tagged: Person, rng: np.random.Generator) -> Person:
    """Comes towards the tagged person on the first crossing, turns to walk 0.7 m beside it for
    2.5-4 s, then turns back."""
    start = tagged.arrival(0) + rng.uniform(0.5, 2.0)
    end = min(start + rng.uniform(2.5, 4.0), tagged.arrival(1) - 0.5)
    heading = _heading(tagged, start)
    offset = rng.choice([-0.7, 0.7]) * _right(heading)
    join, leave = tagged.body(start) + offset, tagged.body(end) + offset
    path = (join + 3.0 * _turn(heading, rng.choice([-30.0, 30.0])), join, leave,
            leave + 5.0 * _turn(heading, rng.choice([-135.0, 135.0])))
    return _walker(path, tagged.speed, start - 3.0 / tagged.speed)


def _overtaker(tagged: Person, rng: np.random.Generator) -> Person:
    """Walks the second crossing 0.6 m to one side, 0.5-0.8 m/s faster, passing half-way."""
    passing = tagged.arrival(1) + rng.uniform(0.4, 0.6) * (tagged.arrival(2) - tagged.arrival(1))
    heading = _heading(tagged, passing)
    speed = tagged.speed + rng.uniform(0.5, 0.8)
    point = tagged.body(passing) + rng.choice([-0.6, 0.6]) * _right(heading)
    behind, ahead = rng.uniform(5.0, 7.0, 2)
    return _walker((point - behind * heading, point + ahead * heading), speed,
                   passing - behind / speed)


def _talker(tagged: Person, rng: np.random.Generator) -> Person:
    """Comes to the tagged person's stop, stands 1.0 m from it while they talk, walks off."""
    (index, seconds), = tagged.pauses
    meet = np.asarray(tagged.path[index]) + 1.0 * _turn(np.array([1.0, 0.0]), rng.uniform(0, 360))
    arrive = tagged.arrival(index) + rng.uniform(0.0, 0.5)
    leave = tagged.arrival(index) + seconds - rng.uniform(0.0, 0.5)
    come, go = (_turn(np.array([1.0, 0.0]), rng.uniform(0, 360)) * rng.uniform(5.0, 7.0)
                for _ in range(2))
    speed = float(rng.uniform(1.0, 1.3))
    walker = _walker((meet + come, meet, meet + go), speed, arrive - np.linalg.norm(come) / speed)
    return _with_pause(walker, 1, leave - arrive)


def _crosser(tagged: Person, t: float, in_front: bool, rng: np.random.Generator) -> Person:
    """Crosses the line of sight from the camera to the tagged person at time t, 0.6-1.5 m in front
    of the tagged person (or behind it), against its walking direction, at 1.0-1.5 m/s."""
    body = tagged.body(t)
    sight = np.asarray(CROWD_CAMERA_POSITION[:2]) - body
    sight /= np.linalg.norm(sight)
    point = body + (1.0 if in_front else -1.0) * rng.uniform(0.6, 1.5) * sight
    across = _right(sight)
    if np.dot(across, _heading(tagged, t)) > 0.0:
        across = -across
    direction = _turn(across, rng.uniform(-25.0, 25.0))
    speed = float(rng.uniform(1.0, 1.5))
    return _walker((point - 6.0 * direction, point + 6.0 * direction), speed, t - 6.0 / speed)


def _wanderer(tagged: Person, rng: np.random.Generator) -> Person:
    """Strolls across the plaza from one side to the other through two random points in it."""
    side = rng.random() < 0.5
    start = np.array([-1.0 if side else 16.0, rng.uniform(0.5, 7.5)])
    end = np.array([16.0 if side else -1.0, rng.uniform(0.5, 7.5)])
    middle = [np.array([rng.uniform(2.0, 13.0), rng.uniform(1.0, 7.0)]) for _ in range(2)]
    horizon = tagged.start_time + tagged.walk_duration
    return _walker((start, *middle, end), float(rng.uniform(0.7, 1.3)),
                   float(rng.uniform(-10.0, horizon - 12.0)))


def _spread_times(tagged: Person, count: int, rng: np.random.Generator) -> list[float]:
    """`count` times during the tagged walk, at least 4 s apart."""
    first, last = tagged.arrival(0) + 2.0, tagged.arrival(len(tagged.path) - 1) - 2.0
    while True:
        times = np.sort(rng.uniform(first, last, count))
        if np.all(np.diff(times) >= 4.0):
            return [float(t) for t in times]


def _walker(path: tuple[np.ndarray, ...], speed: float, start_time: float) -> Person:
    """An untagged person present from the start to the end of a walk along `path`."""
    person = Person(path=tuple((float(x), float(y)) for x, y in path), tag_id=None,
                    speed=float(speed), start_time=float(start_time), appear=float(start_time))
    return _with_vanish(person)


def _with_pause(person: Person, index: int, seconds: float) -> Person:
    """The person standing `seconds` at path point `index`, leaving the scene at the walk's end."""
    return _with_vanish(replace(person, pauses=((index, float(seconds)),)))


def _with_vanish(person: Person) -> Person:
    """The person leaving the scene at the end of the walk."""
    return replace(person, vanish=person.start_time + person.walk_duration)


def _heading(person: Person, t: float) -> np.ndarray:
    """Unit walking direction (x, y) at time t."""
    yaw = person.heading(t)
    return np.array([np.cos(yaw), np.sin(yaw)])


def _right(direction: np.ndarray) -> np.ndarray:
    """The unit vector 90 deg clockwise of a direction (to its right)."""
    return np.array([direction[1], -direction[0]])


def _turn(direction: np.ndarray, degrees: float) -> np.ndarray:
    """A direction turned counter-clockwise by `degrees`."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]])
