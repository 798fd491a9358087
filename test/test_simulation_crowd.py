"""The `crowd` scenario: seeded, the scene the issue asks for, detections with the statistics of a
real detector on real surveillance footage (DESIGN.md §7b), the tagged path crossing others, and
the identity CSV beside the bag (one row per box)."""
from dataclasses import dataclass, field

import numpy as np
import pytest

from people_detector.detections import decode
from wsn_fusion_ros.bag import bagio
from wsn_fusion_ros.sim import simulate as simulate_cli
from wsn_fusion_ros.sim.crowd import CROWD_CAMERA_POSITION, TrueBox, crowd, true_boxes
from wsn_fusion_ros.sim.identity import (HEADER, identity_rows, people_in, read_identity,
                                         write_identity)
from wsn_fusion_ros.sim.simulation import (FALSE_POSITIVE, START_STAMP, Person, SimulatedRun,
                                       simulate)

SEEDS = (1, 2, 3)


@dataclass
class DetectorStats:
    """What §7b measures, from a simulated run and the true boxes."""

    frames: int = 0
    in_view: int = 0
    detected: int = 0
    false_positives: int = 0
    merged: int = 0
    miss_runs: list[int] = field(default_factory=list)
    centre_u: list[float] = field(default_factory=list)
    centre_v: list[float] = field(default_factory=list)
    height_ratio: list[float] = field(default_factory=list)
    heights: list[float] = field(default_factory=list)
    tagged_frames: int = 0
    tagged_with_neighbour: int = 0


def _truth(run: SimulatedRun) -> list[dict[int, TrueBox]]:
    camera = run.scenario.camera()
    return [true_boxes(run.scenario, camera, stamp - START_STAMP) for stamp, _, _ in run.frames]


def measure(run: SimulatedRun, stats: DetectorStats) -> DetectorStats:
    """Add one run to `stats`: a person in view counts as detected by its own box or by a merged
    box it leads (the nearest person of the merge); box errors from own boxes only; a miss run
    ends with a detection or when the person leaves the view."""
    scenario, running = run.scenario, {}
    for (_, boxes, _), labels, truth in zip(run.frames, run.identities, _truth(run)):
        stats.frames += 1
        stats.false_positives += labels.count(FALSE_POSITIVE)
        leaders = [label.removeprefix("merged:").split("+")[0] for label in labels
                   if label.startswith("merged:")]
        stats.merged += len(leaders)
        own = dict(zip(labels, boxes))
        for k in range(len(scenario.people)):
            label = scenario.person_label(k)
            if k in truth and label not in own and label not in leaders:
                running[k] = running.get(k, 0) + 1
            elif running.get(k):
                stats.miss_runs.append(running.pop(k))
            if k in truth:
                _count_person(stats, truth[k], own.get(label), label in own or label in leaders)
        _count_neighbour(stats, truth)
    stats.miss_runs += [n for n in running.values() if n]
    return stats


def _count_person(stats: DetectorStats, true: TrueBox, box, detected: bool) -> None:
    stats.in_view += 1
    stats.detected += detected
    stats.heights.append(true.box.height)
    if box is not None:
        h = true.box.height
        stats.centre_u.append((box.u - true.box.u) / h)
        stats.centre_v.append((box.v - true.box.v) / h)
        stats.height_ratio.append(box.height / h)


def _count_neighbour(stats: DetectorStats, truth: dict[int, TrueBox]) -> None:
    """Another person's box centre within 1.5 box widths of the tagged person's (index 0)."""
    if 0 not in truth:
        return
    stats.tagged_frames += 1
    tagged = truth[0].box
    stats.tagged_with_neighbour += any(
        np.hypot(true.box.u - tagged.u, true.box.v - tagged.v) < 1.5 * tagged.width
        for k, true in truth.items() if k != 0)


@pytest.fixture(scope="module")
def runs():
    return {seed: simulate(crowd(seed)) for seed in SEEDS}


@pytest.fixture(scope="module")
def stats(runs):
    pooled = DetectorStats()
    for run in runs.values():
        measure(run, pooled)
    return pooled


def test_same_seed_same_run_other_seeds_differ(runs):
    again = simulate(crowd(1))
    assert again.frames == runs[1].frames and again.identities == runs[1].identities
    assert again.ranges == runs[1].ranges and again.truth == runs[1].truth
    paths = {seed: run.scenario.people[0].path for seed, run in runs.items()}
    assert len(set(paths.values())) == len(SEEDS)


def test_the_scene_of_the_issue():
    scenario = crowd(1)
    x, y, z = scenario.camera_position
    tx, ty, tz = scenario.camera_target
    pitch = np.degrees(np.arctan2(z - tz, np.hypot(tx - x, ty - y)))
    assert 6.0 <= z <= 8.0 and 15.0 <= pitch <= 30.0
    assert scenario.image_size == (480, 360) and scenario.camera_rate == 10.0
    assert scenario.tag_ids == ("tag_1",) and len(scenario.people) - 1 >= 6
    assert 6 <= len(scenario.anchors) <= 8
    assert all(anchor[2] == 2.5 for anchor in scenario.anchors.values())
    assert 40.0 <= scenario.duration <= 60.0
    assert scenario.camera_measurement == "pixel"


def test_misses_come_in_bursts_at_the_real_recall(stats):
    assert 0.62 <= stats.detected / stats.in_view <= 0.74  # §7b: 0.68
    runs = np.array(stats.miss_runs)
    assert 2.8 <= runs.mean() <= 4.3  # §7b: mean 3.5 frames
    assert np.median(runs) <= 3 and 5 <= np.quantile(runs, 0.9) <= 9  # §7b: median 2, 90 % <= 7
    assert runs.max() >= 15  # occlusion: long runs happen


def test_false_positives_and_merged_boxes(stats):
    assert 0.14 <= stats.false_positives / stats.frames <= 0.30  # §7b: 0.21 per frame
    assert stats.merged / stats.frames >= 0.03  # §7b: 48 boxes spanned two people


def test_false_positives_sit_on_a_few_fixed_spots(runs):
    for run in runs.values():
        spots = {(round(box.u / 20), round(box.v / 20))
                 for (_, boxes, _), labels in zip(run.frames, run.identities)
                 for box, label in zip(boxes, labels) if label == FALSE_POSITIVE}
        assert 1 <= len(spots) <= 16  # four spots, 3 % jitter: a few 20 px cells each


def test_box_errors_in_units_of_the_box_height(stats):
    for values, mean, sd in ((stats.centre_u, -0.04, 0.06), (stats.centre_v, 0.06, 0.07),
                             (stats.height_ratio, 1.04, 0.14)):
        assert abs(np.mean(values) - mean) <= 0.01 and abs(np.std(values) - sd) <= 0.015


def test_people_are_40_to_80_px_tall(stats):
    heights = np.array(stats.heights)
    assert 45.0 <= np.median(heights) <= 60.0  # §7b: median 50 px
    assert np.quantile(heights, 0.1) >= 40.0 and np.quantile(heights, 0.9) <= 80.0


def test_another_person_near_the_tagged_one_in_a_good_fraction_of_frames(stats):
    assert stats.tagged_frames == stats.frames  # the tagged person stays in view
    assert 0.17 <= stats.tagged_with_neighbour / stats.tagged_frames <= 0.6  # §7b: 17 %


def _encounters(tagged: Person, other: Person, times: np.ndarray) -> tuple[int, int]:
    """(times `other` comes within 1.2 m of the tagged person, times the two swap sides in the
    image while their boxes overlap in height)."""
    camera, close, swaps, side = crowd(1).camera(), False, 0, 0
    meetings = 0
    for t in times:
        if not (tagged.present(t) and other.present(t)):
            close, side = False, 0
            continue
        a, b = tagged.body(t), other.body(t)
        near = np.linalg.norm(a - b) < 1.2
        meetings += near and not close
        close = near
        (ua, va), _ = camera.project(np.array([*a, 0.9]))
        (ub, vb), _ = camera.project(np.array([*b, 0.9]))
        now = int(np.sign(ub - ua)) if abs(vb - va) < 40.0 else 0
        swaps += bool(side and now and now != side)
        side = now or side
    return meetings, swaps


@pytest.mark.parametrize("seed", range(1, 11))
def test_the_tagged_path_crosses_others_several_times(seed):
    scenario = crowd(seed)
    tagged, *others = scenario.people
    times = np.arange(0.0, scenario.duration, 0.1)
    counts = np.array([_encounters(tagged, other, times) for other in others])
    assert counts[:, 0].sum() >= 3  # side by side, overtaking, stopping to talk
    assert counts[:, 1].sum() >= 4  # crossing in front of / behind it in the image
    assert np.linalg.norm(np.asarray(CROWD_CAMERA_POSITION[:2]) - tagged.body(0.0)) > 7.0


def test_a_person_stands_still_during_a_pause():
    walker = Person(path=((0.0, 0.0), (2.0, 0.0), (2.0, 3.0)), speed=1.0, pauses=((1, 4.0),))
    assert walker.walk_duration == 9.0 and walker.arrival(1) == 2.0 and walker.arrival(2) == 9.0
    for t in (2.0, 4.0, 6.0):
        assert np.allclose(walker.body(t), (2.0, 0.0))
    assert np.allclose(walker.body(7.0), (2.0, 1.0)) and np.allclose(walker.body(1.0), (1.0, 0.0))


def test_identity_csv_round_trips(tmp_path, runs):
    rows = identity_rows(runs[1].frames, runs[1].identities)
    write_identity(tmp_path / "id.csv", rows)
    assert (tmp_path / "id.csv").read_text().splitlines()[0] == ",".join(HEADER)
    table = read_identity(tmp_path / "id.csv")
    assert len(table) == len(rows) == sum(len(boxes) for _, boxes, _ in runs[1].frames)
    assert all(table[t, frame, u, v] == person for t, frame, u, v, person in rows)
    (tmp_path / "bad.csv").write_text("a,b\n")
    with pytest.raises(ValueError, match="not an identity CSV"):
        read_identity(tmp_path / "bad.csv")


def test_the_people_a_box_is_of_by_its_label():
    assert people_in("tag_1") == ("tag_1",)
    assert people_in("merged:person_3+tag_1") == ("person_3", "tag_1")
    assert people_in(FALSE_POSITIVE) == ()


@pytest.mark.parametrize("scenario", ["crowd", "hallway_two_people"])
def test_one_identity_row_per_box_in_the_bag(tmp_path, scenario):
    bag = tmp_path / "run"
    assert simulate_cli.main(["--scenario", scenario, "--seed", "2", "--output", str(bag)]) == 0
    table = read_identity(tmp_path / "run.identity.csv")
    keys = [(bagio.stamp_seconds(m.msg.header), m.msg.header.frame_id, box.u, box.v)
            for m in bagio.read_messages(bag, ["/camera/detections"]) for box in decode(m.msg)]
    assert len(keys) == len(table) and set(keys) == set(table)
    people = {"tag_1", FALSE_POSITIVE, *(f"person_{k}" for k in range(2, 13))}
    assert all(p in people or p.startswith("merged:") for p in table.values())
    if scenario == "crowd":
        assert "tag_1" in table.values() and any(p.startswith("merged:") for p in table.values())


def test_identity_out_overrides_the_path(tmp_path):
    target = tmp_path / "elsewhere.csv"
    assert simulate_cli.main(["--scenario", "hallway_away", "--output", str(tmp_path / "bag"),
                              "--identity-out", str(target)]) == 0
    assert target.exists() and not (tmp_path / "bag.identity.csv").exists()
    assert set(read_identity(target).values()) <= {"tag_1", FALSE_POSITIVE}
