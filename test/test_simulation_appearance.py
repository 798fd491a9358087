"""Simulated appearance (issue 27): people look like themselves, alike people and merged boxes
blur it as on real footage, and a bag carries it only when asked."""
import numpy as np
import pytest

from people_detector import detections
from people_detector.descriptor import LENGTH, PARTS, fits, similarity
from people_detector.evaluation import appearance_pairs, roc_auc
from wsn_fusion_ros.bag import bagio
from wsn_fusion_ros.sim.appearance import AppearanceModel, descriptors
from wsn_fusion_ros.sim.scenarios import SCENARIOS
from wsn_fusion_ros.sim.simulate import write_bag
from wsn_fusion_ros.sim.simulation import FALSE_POSITIVE, simulate

FPS = 15  # the crowd camera's


@pytest.fixture(scope="module")
def crowd():
    run = simulate(SCENARIOS["crowd"](1))
    return run, descriptors(run.frames, run.identities, 640.0, np.random.default_rng(5))


def by_frame(run, looks, keep=lambda label: not label.startswith("merged")
             and label != FALSE_POSITIVE):
    return {k: {label: d for label, d in zip(labels, look) if keep(label)}
            for k, (labels, look) in enumerate(zip(run.identities, looks))}


def test_descriptors_have_the_detectors_layout(crowd):
    run, looks = crowd
    assert len(looks) == len(run.frames)
    for (_, boxes, _), look in zip(run.frames, looks):
        assert look.shape == (len(boxes), LENGTH) and look.dtype == np.float32
    parts = np.concatenate(looks).reshape(-1, len(PARTS), LENGTH // len(PARTS))
    assert np.allclose((parts ** 2).sum(axis=2), 1.0, atol=1e-4)


def test_the_crowd_is_told_apart_about_as_well_as_tud_campus(crowd):
    """bench/bench_appearance.py on TUD-Campus: AUC 0.997 frame to frame, 0.784 across 1-3 s;
    median similarity 0.99 / 0.89 (same person), 0.65 (two people)."""
    run, looks = crowd
    same, other = appearance_pairs(by_frame(run, looks), 1, 1, similarity)
    assert roc_auc(same, other) > 0.97 and np.median(same) > 0.97
    assert 0.55 < np.median(other) < 0.75
    same, other = appearance_pairs(by_frame(run, looks), FPS, 3 * FPS, similarity)
    assert 0.7 < roc_auc(same, other) < 0.9 and 0.75 < np.median(same) < 0.95


def test_a_merged_box_looks_like_both_its_people_clutter_like_nobody(crowd):
    run, looks = crowd
    checked = 0
    for k, (labels, look) in enumerate(zip(run.identities, looks)):
        for label, d in zip(labels, look):
            if not label.startswith("merged:"):
                continue
            members = label.removeprefix("merged:").split("+")
            neighbours = [by_frame(run, looks)[j] for j in range(max(k - 3, 0), k + 4)]
            for member in members:
                seen = [f[member] for f in neighbours if member in f]
                if seen:
                    assert similarity(d, seen[0]) > 0.6
                    checked += 1
    assert checked >= 5
    clutter = [d for labels, look in zip(run.identities, looks)
               for label, d in zip(labels, look) if label == FALSE_POSITIVE]
    people = [d for f in by_frame(run, looks).values() for d in f.values()]
    assert np.median([similarity(c, p) for c in clutter[:20] for p in people[:50]]) < 0.7


def test_a_bag_carries_appearance_only_when_asked_and_the_same_boxes_either_way(tmp_path):
    run = simulate(SCENARIOS["hallway_two_people"](1))
    write_bag(run, tmp_path / "plain")
    write_bag(run, tmp_path / "looks", appearance=True)
    clouds = {name: [m.msg for m in bagio.read_messages(tmp_path / name)
                     if m.topic.endswith("detections")] for name in ("plain", "looks")}
    assert [detections.decode(c) for c in clouds["plain"]] == [detections.decode(c)
                                                              for c in clouds["looks"]]
    assert all(detections.decode_appearance(c) is None for c in clouds["plain"])
    with_looks = [detections.decode_appearance(c) for c in clouds["looks"]]
    assert all(d.shape == (len(detections.decode(c)), LENGTH)
               for d, c in zip(with_looks, clouds["looks"]))


def test_a_stronger_drift_makes_a_person_harder_to_recognise_across_seconds(crowd):
    run, _ = crowd
    aucs = []
    for drift in (0.1, 0.45):
        looks = descriptors(run.frames, run.identities, 640.0, np.random.default_rng(5),
                            AppearanceModel(drift_share=drift))
        aucs.append(roc_auc(*appearance_pairs(by_frame(run, looks), FPS, 3 * FPS, similarity)))
    assert aucs[0] > aucs[1] + 0.05


def test_descriptors_fit_their_boxes_only_with_one_finite_row_each():
    good = np.full((3, LENGTH), 0.1, dtype=np.float32)
    assert fits(good, 3)
    assert not fits(good, 2)  # a row per box
    assert not fits(good[:, :-1], 3)  # another length
    bad = good.copy()
    bad[1, 4] = np.nan
    assert not fits(bad, 3)
