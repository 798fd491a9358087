"""Sites unlike the paper's hallway, with range errors as real UWB has them (module uwb): the
deployment matrix that every range default is judged on (bench/bench_deployments.py).

- `corridor`: four anchors in a cluster 2 m across at one end (mounted on a vehicle), the tag
  carried from beside them out to 50 m, round two loops there and back; the cluster's baseline
  sees the tag's bearing poorly at 50 m, and its body shadows every anchor at once.
- `platform`: six anchors only inside a car 2.65 m x 12 m whose walls add excess path; the tag
  approaches along the platform from 30 m, boards through the middle door and sits down.
- `sparse`: three anchors, nearly in a line (18 m long, 0.8 m out of line), the tag walking a
  loop on one side: weak geometry along the line's normal near it, and a mirror image behind it.
Each has a camera, as such a site would (boxes from the simple detector model).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .simulation import Person, Scenario
from .uwb import UwbErrors

CORRIDOR_ANCHORS = {"anchor_1": (0.0, 0.0, 1.2), "anchor_2": (2.0, 0.1, 1.6),
                    "anchor_3": (0.1, 1.8, 1.9), "anchor_4": (1.9, 1.9, 1.1)}
PLATFORM_CAR = (2.65, 12.0)  # m: the car's width (x) and length (y), from the origin
PLATFORM_DOOR_Y, PLATFORM_DOOR_WIDTH = 6.0, 1.3
PLATFORM_ANCHORS = {f"anchor_{k + 1}": (0.1 if k % 2 == 0 else PLATFORM_CAR[0] - 0.1,
                                        1.0 + 2.0 * k, 2.1) for k in range(6)}
SPARSE_ANCHORS = {"anchor_1": (0.0, 0.0, 2.5), "anchor_2": (9.0, 0.8, 2.5),
                  "anchor_3": (18.0, 0.0, 2.5)}
WALL_EXCESS = 0.6  # m: a car's wall on the direct path


def _loop(centre: tuple[float, float], radius: float, start_angle: float, turns: int = 2,
          points: int = 12) -> tuple[tuple[float, float], ...]:
    angles = start_angle + np.linspace(0.0, 2 * np.pi * turns, points * turns + 1)
    return tuple((float(centre[0] + radius * np.cos(a)), float(centre[1] + radius * np.sin(a)))
                 for a in angles)


def corridor(seed: int = 1) -> Scenario:
    """The vehicle-mounted cluster at one end of a corridor, the tag out to 50 m and back."""
    out_and_back = ((3.0, 1.0), (46.0, 1.5), *_loop((50.0, 1.5), 4.0, np.pi), (3.0, 1.0))
    person = Person(path=out_and_back, speed=1.3, weave_amplitude=0.3, start_time=2.0)
    return Scenario(name="corridor", anchors=CORRIDOR_ANCHORS, camera_position=(1.0, 0.9, 2.2),
                    camera_target=(30.0, 1.0, 0.9), people=(person,),
                    duration=person.start_time + person.walk_duration + 3.0,
                    camera_measurement="pixel", uwb=UwbErrors(), seed=seed)


def platform_walls() -> tuple[tuple[tuple[float, float, float, float], float], ...]:
    """The car's walls (the door in the platform side open) with their excess path."""
    width, length = PLATFORM_CAR
    low, high = PLATFORM_DOOR_Y - PLATFORM_DOOR_WIDTH / 2, PLATFORM_DOOR_Y + PLATFORM_DOOR_WIDTH / 2
    segments = ((0.0, 0.0, width, 0.0), (width, 0.0, width, length), (0.0, length, width, length),
                (0.0, 0.0, 0.0, low), (0.0, high, 0.0, length))
    return tuple((segment, WALL_EXCESS) for segment in segments)


def platform(seed: int = 1) -> Scenario:
    """Anchors only inside the car; the tag walks the platform from 30 m away and boards."""
    door = PLATFORM_DOOR_Y
    path = ((-2.5, -24.0), (-1.2, door - 1.5), (-0.4, door), (1.3, door), (1.3, door + 3.0),
            (0.6, door + 3.0))
    person = Person(path=path, speed=1.2, weave_amplitude=0.2, start_time=2.0, pauses=((5, 6.0),))
    return Scenario(name="platform", anchors=PLATFORM_ANCHORS, camera_position=(-0.3, -2.0, 3.0),
                    camera_target=(-1.5, 10.0, 0.0), people=(person,),
                    duration=person.start_time + person.walk_duration + 2.0,
                    camera_measurement="pixel", uwb=UwbErrors(walls=platform_walls()), seed=seed)


def sparse(seed: int = 1) -> Scenario:
    """Three anchors nearly in a line, the tag walking twice round a loop on one side."""
    loop = ((2.0, 3.0), (16.0, 3.0), (16.0, 10.0), (2.0, 10.0))
    person = Person(path=(*loop, *loop, (2.0, 3.0)), speed=1.3, start_time=2.0)
    return Scenario(name="sparse", anchors=SPARSE_ANCHORS, camera_position=(9.0, -2.0, 3.5),
                    camera_target=(9.0, 8.0, 0.0), people=(person,),
                    duration=person.start_time + person.walk_duration + 2.0,
                    camera_measurement="pixel", uwb=UwbErrors(), seed=seed)


def with_uwb_errors(scenario: Scenario) -> Scenario:
    """A scenario with range errors as real UWB has them (module uwb) instead of white noise:
    per-anchor biases 0.1-0.3 m, correlated errors with time constants 0.5-3 s, NLOS excess, at
    the scenario's own ranging rate."""
    per_anchor = scenario.ranging_rate / len(scenario.anchors)
    return replace(scenario, uwb=UwbErrors(epoch_rate=per_anchor))
