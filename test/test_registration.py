"""Passenger registration (issue 14): inside probability, hysteresis, zone parameters, the
tram_stop scenario, evaluate's scores and the live node's events against evaluate's."""
import csv
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from wsn_fusion_ros.params import ParamError, build_config, load_params_file
from wsn_fusion_ros.filter.registration import (ALIGHTED, BOARDED, INSIDE, OUTSIDE, UNKNOWN, Registrar,
                                         Registration, RegistrationConfig, inside_probability,
                                         parse_polygon, point_in_polygon, shared_edges)

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_away", ROOT / "bags" / "hallway_away.yaml"
CAR = parse_polygon([0.0, 0.0, 2.65, 0.0, 2.65, 30.0, 0.0, 30.0])
L_SHAPE = parse_polygon([0, 0, 3, 0, 3, 1, 1, 1, 1, 3, 0, 3])
# the hallway walker (y 1.5 -> 18.5) "boards" a vehicle whose floor starts at y = 10
HALLWAY_ZONES = {"zones": {"vehicle": [-1.0, 10.0, 3.5, 10.0, 3.5, 25.0, -1.0, 25.0],
                           "street": [-1.0, -2.0, 3.5, -2.0, 3.5, 10.0, -1.0, 10.0]},
                 "interior": ["vehicle"]}


def _contains(vertices, points):
    from matplotlib.path import Path as MplPath
    return MplPath(vertices).contains_points(points)


@pytest.mark.parametrize("polygon", [CAR, L_SHAPE, parse_polygon([0, 0, 2, 0.5, 0.5, 2])])
def test_polygon_probability_matches_monte_carlo(polygon):
    rng = np.random.default_rng(7)
    samples = 200_000
    for _ in range(8):
        mean = rng.uniform(-0.8, 2.8, 2)
        a = rng.normal(size=(2, 2)) * rng.uniform(0.1, 0.8)
        cov = a @ a.T + 0.005 * np.eye(2)
        exact = inside_probability(mean, cov, [polygon])
        mc = _contains(polygon, rng.multivariate_normal(mean, cov, samples)).mean()
        sd = np.sqrt(max(mc * (1 - mc), 1e-6) / samples)
        assert abs(exact - mc) < 5 * sd + 1e-4, (mean, cov, exact, mc)


def test_probability_far_from_the_walls_is_certain_and_sums_over_polygons():
    cov = np.diag([0.04, 0.09])
    assert inside_probability((1.3, 15.0), cov / 4, [CAR]) == 1.0  # 6.5 sigma: exactly
    assert inside_probability((1.3, 15.0), cov, [CAR]) == pytest.approx(1.0, abs=1e-9)
    assert inside_probability((-3.0, 15.0), cov, [CAR]) == 0.0
    assert inside_probability((0.0, 15.0), np.diag([0.04, 0.04]), [CAR]) == pytest.approx(0.5)
    halves = [parse_polygon([0, 0, 2.65, 0, 2.65, 15, 0, 15]),
              parse_polygon([0, 15, 2.65, 15, 2.65, 30, 0, 30])]
    for mean in [(0.1, 14.8), (1.0, 15.2), (2.7, 3.0)]:
        assert inside_probability(mean, cov, halves) == pytest.approx(
            inside_probability(mean, cov, [CAR]), abs=1e-12)


def _config(**kw):
    return RegistrationConfig({"car": CAR}, ("car",), **kw)


def _walk(xs, rate=10.0, sigma=0.2, rng=None):
    """P(inside) of a track at x positions (y = 15, beside a door), one update per 1/rate s."""
    cov = np.diag([sigma**2, sigma**2])
    for k, x in enumerate(xs):
        noise = 0.0 if rng is None else rng.normal(0.0, sigma / 2)
        yield k / rate, inside_probability((x + noise, 15.0), cov, [CAR])


def test_hovering_at_the_door_toggles_at_most_once():
    rng = np.random.default_rng(3)
    approach = np.linspace(-1.5, -0.1, 20)
    hover = 0.15 * np.sin(np.linspace(0, 12 * np.pi, 300))  # 30 s in the doorway, +-0.15 m
    xs = np.concatenate([approach, hover, np.linspace(0.0, 1.3, 20), np.full(20, 1.3)])
    registrar = Registrar(_config(), "tag_1", "fused")
    transitions = [t for stamp, p in _walk(xs, rng=rng) if (t := registrar.update(stamp, p))]
    assert [t.event for t in transitions] == [OUTSIDE, BOARDED]
    # hovering alone (never all the way in): it stays registered outside
    registrar = Registrar(_config(), "tag_2", "fused")
    transitions = [t for stamp, p in _walk(np.concatenate([approach, hover]), rng=rng)
                   if (t := registrar.update(stamp, p))]
    assert [t.event for t in transitions] == [OUTSIDE]


def test_states_unknown_until_started_and_while_predict_only_and_crossing_stamp():
    registrar = Registrar(_config(min_dwell_s=0.5), "tag_1", "fused")
    assert registrar.state == UNKNOWN
    xs = np.concatenate([np.full(10, -1.0), np.linspace(-1.0, 1.0, 21), np.full(10, 1.0)])
    transitions = [t for stamp, p in _walk(xs, sigma=0.1) if (t := registrar.update(stamp, p))]
    assert [t.event for t in transitions] == [OUTSIDE, BOARDED]
    boarded = transitions[1]
    assert boarded.crossing_stamp == pytest.approx(2.0, abs=0.01)  # x = 0 at the 21st update
    assert boarded.stamp >= boarded.crossing_stamp + 0.5 and boarded.previous == OUTSIDE
    assert registrar.state == INSIDE
    registrar.lost()  # predict-only
    assert registrar.state == UNKNOWN and registrar.registered == INSIDE
    assert registrar.update(10.0, 0.999) is None and registrar.state == INSIDE  # no new event
    # after a gap (gap_s) no crossing is seen: the other side needs first_evidence, and the
    # crossing stamp is the first update after the gap
    out = [t for stamp, p in _walk(np.full(8, -1.0)) if (t := registrar.update(20 + stamp, p))]
    assert out == []  # 0.7 s: evidence 0.7 * (4 - logit 0.73) < first_evidence
    out = [t for stamp, p in _walk(np.full(20, -1.0)) if (t := registrar.update(20.8 + stamp, p))]
    assert [(t.event, t.crossing_stamp) for t in out] == [(ALIGHTED, 20.0)]


# a car 2.65 m x 30 m with one door 1.3 m wide at y = 15 in its x = 0 wall
DOOR = parse_polygon([-0.5, 14.35, 0.0, 14.35, 0.0, 15.65, -0.5, 15.65])


def _door_config(**kw):
    return RegistrationConfig({"car": CAR, "door": DOOR}, ("car",),
                              door_lines=tuple(shared_edges(CAR, DOOR)), **kw)


def _feed(registrar, points, start=0.0, rate=10.0, sigma=0.3):
    """Updates of a track at (x, y) points, one per 1/rate s from `start`; the transitions."""
    cov = np.diag([sigma**2, 0.2**2])
    transitions = []
    for k, point in enumerate(points):
        p = inside_probability(point, cov, [CAR])
        if (t := registrar.update(start + k / rate, p, point)):
            transitions.append(t)
    return transitions


def test_door_lines_follow_from_the_zones():
    from wsn_fusion_ros.sim.tram import DOOR_WIDTH, DOORS_Y, registration_params
    params = registration_params()
    flat = {**{f"registration.zones.{k}": v for k, v in params["zones"].items()},
            "registration.interior": params["interior"]}
    lines = build_config(_flat(**{"doors": params["doors"]}) | flat).registration.door_lines
    spans = sorted(y for line in lines for y in (min(line[:, 1]), max(line[:, 1])))
    assert spans == pytest.approx([y + side * DOOR_WIDTH / 2 for y in DOORS_Y for side in (-1, 1)])
    assert all(np.allclose(l[:, 0], 0.0) for l in lines)  # on the car's platform wall
    # default doors '*': every zone that is not interior, here the platform along the whole wall
    wall = build_config(_flat() | flat).registration.door_lines
    assert len(wall) == 5 and any(sorted(line[:, 1]) == pytest.approx([0.0, 30.0])
                                  for line in wall)  # the platform's shared edge and the doors
    assert shared_edges(CAR, parse_polygon([3, 0, 4, 0, 4, 1])) == []


def test_a_track_that_leaves_through_a_wall_stays_registered_and_alights_through_the_door():
    registrar = Registrar(_door_config(), "tag_1", "fused")
    walk_in = ([(-1.5, 15.0)] * 20 + [(x, 15.0) for x in np.linspace(-1.5, 1.3, 29)]
               + [(1.3, 15.0)] * 40)
    assert [t.event for t in _feed(registrar, walk_in)] == [OUTSIDE, BOARDED]
    # the estimate jumps out through the wall at y = 8 (no door there) and stays out for 5 s
    wall = [(1.3, 8.0)] * 5 + [(-1.2, 8.0)] * 50
    assert _feed(registrar, wall, start=8.9) == [] and registrar.registered == INSIDE
    # back in, then out through the door: alighted, stamped when the track crossed the door line
    # (x = 0 at the 24th update, 2.3 s after the start)
    out = [(1.3, 15.0)] * 10 + [(x, 15.0) for x in np.linspace(1.3, -1.5, 29)] + [(-1.5, 15.0)] * 30
    transitions = _feed(registrar, out, start=14.4)
    assert [t.event for t in transitions] == [ALIGHTED]
    assert transitions[0].crossing_stamp == pytest.approx(16.7, abs=0.1)
    assert transitions[0].stamp - transitions[0].crossing_stamp < 1.5


def test_a_brief_confident_excursion_through_the_door_does_not_toggle():
    """A passenger standing 0.5 m inside a door; the estimate jumps 1.5 m out through the door."""
    def run(excursion_updates):
        registrar = Registrar(_door_config(), "tag_1", "fused")
        stay = [(0.5, 15.0)] * 100
        points = stay + [(-1.0, 15.0)] * excursion_updates + stay
        return [t.event for t in _feed(registrar, points)]
    assert run(3) == [BOARDED]  # 0.3 s out: not enough evidence
    assert run(30) == [BOARDED, ALIGHTED, BOARDED]  # 3 s out: it is believed


def test_a_track_standing_at_the_door_needs_more_evidence_than_one_that_walks_through():
    """The same 1.2 s excursion 1.5 m out through the door: from a passenger standing 0.5 m inside
    it (approach_m) is not enough, from one who walked up from the aisle it is an alighting."""
    def events(start_x):
        registrar = Registrar(_door_config(), "tag_1", "fused")
        approach = [(x, 15.0) for x in np.linspace(start_x, 0.5, 30)]  # 3 s (or standing)
        points = [(start_x, 15.0)] * 60 + approach + [(-1.5, 15.0)] * 12 + [(0.5, 15.0)] * 30
        return [t.event for t in _feed(registrar, points)]
    assert events(0.5) == [BOARDED]  # standing at the door: needs first_evidence
    assert events(2.3) == [BOARDED, ALIGHTED, BOARDED]  # walked 1.8 m to the door: evidence


def test_fused_estimates_without_ranges_are_no_evidence():
    """With the WSN-only twin silent (no ranges: camera boxes alone), fused estimates change
    nothing and the fused state is unknown."""
    registration = Registration(_door_config(), ["tag_1"])
    cov = np.diag([0.04, 0.04])
    for k in range(60):  # both filters: outside
        for name in ("wsn", "fused"):
            registration.observe("tag_1", name, k / 10, (-1.5, 15.0), cov)
    fused = registration.registrars[("tag_1", "fused")]
    assert fused.state == OUTSIDE
    for k in range(100):  # the ranges stopped at 5.9 s; from 7 s camera-only updates inside
        registration.observe("tag_1", "fused", 7.0 + k / 10, (1.3, 15.0), cov)
    assert fused.state == UNKNOWN and fused.registered == OUTSIDE
    assert [t.event for t in registration.take()] == [OUTSIDE, OUTSIDE]  # fused and wsn firsts


def _flat(zones=None, **registration):
    flat = load_params_file(PARAMS)
    for name, polygon in (zones or {}).items():
        flat[f"registration.zones.{name}"] = polygon
    flat.update({f"registration.{k}": v for k, v in registration.items()})
    return flat


@pytest.mark.parametrize("zones, extra, message", [
    ({"car": [0, 0, 1, 0]}, {}, "registration.zones.car: must be a list [x1, y1, x2, y2, ...] of "
     "at least 3 vertices"),
    ({"car": [0, 0, 1, 0, 1]}, {}, "registration.zones.car: must be a list"),
    ({"car": [0, 0, 1, 0, 1, float("nan")]}, {}, "registration.zones.car: every coordinate must "
     "be a finite number"),
    ({"car": [0, 0, 1, 1, 1, 0, 0, 1]}, {}, "registration.zones.car: not a simple polygon: edges "),
    ({"car": [0, 0, 1, 0, 2, 0]}, {}, "registration.zones.car: not a simple polygon: edges 1 and 3 "
     "fold back"),
    ({"car": [0, 0, 1, 0, 1, 1]}, {"interior": ["tram"]}, "registration.interior: 'tram' is not a "
     "zone (zones: car)"),
    ({"a": [0, 0, 2, 0, 2, 2, 0, 2], "b": [1, 1, 3, 1, 3, 3, 1, 3]}, {"interior": ["a", "b"]},
     "registration.interior: zones a and b overlap"),
    ({"car": [0, 0, 1, 0, 1, 1]}, {"interior": ["car"], "enter_probability": 1.2},
     "registration.enter_probability: must be in (0.5, 1)"),
    ({}, {"min_dwel_s": 1.0}, "registration.min_dwel_s: unknown parameter"),
    ({"car": [0, 0, 1, 0, 1, 1]}, {"interior": ["car"], "doors": ["gate"]},
     "registration.doors: 'gate' is not a zone (zones: car)"),
    ({"car": [0, 0, 1, 0, 1, 1]}, {"interior": ["car"], "doors": ["car"]},
     "registration.doors: 'car' is an interior zone"),
    ({"car": [0, 0, 1, 0, 1, 1, 0, 1], "gate": [3, 0, 4, 0, 4, 1]},
     {"interior": ["car"], "doors": ["gate"]},
     "registration.doors: zone gate shares no edge with the interior (car)"),
    ({"car": [0, 0, 1, 0, 1, 1]}, {"interior": ["car"], "evidence": 0.0},
     "registration.evidence: must be > 0"),
])
def test_bad_zone_parameters_are_one_line_errors(zones, extra, message):
    with pytest.raises(ParamError) as error:
        build_config(_flat(zones, **extra))
    assert str(error.value).startswith(message) and "\n" not in str(error.value)


def test_zones_are_parsed_and_optional():
    assert build_config(load_params_file(PARAMS)).registration is None
    config = build_config(_flat({"car": [0, 0, 0, 3, 2, 3, 2, 0]}, interior=["car"],
                                min_dwell_s=1.5)).registration
    assert config.interior == ("car",) and config.min_dwell_s == 1.5
    assert config.zones["car"].shape == (4, 2)
    assert point_in_polygon((1.0, 1.0), config.zones["car"])  # clockwise input, same polygon


def _params_with_zones(tmp_path, registration):
    document = yaml.safe_load(PARAMS.read_text())
    document["fusion_node"]["ros__parameters"]["registration"] = registration
    path = tmp_path / "zones.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_bad_zone_in_a_params_file_stops_evaluate_and_fusion_node_with_one_line(tmp_path):
    params = _params_with_zones(tmp_path, {"zones": {"car": [0, 0, 1, 1, 1, 0, 0, 1]},
                                           "interior": ["car"]})
    for command in ([sys.executable, "-m", "wsn_fusion_ros.evaluate", str(BAG), "--params-file",
                     str(params), "--output-dir", str(tmp_path / "out")],
                    [sys.executable, "-m", "wsn_fusion_ros.fusion_node", "--ros-args",
                     "--params-file", str(params)]):
        done = subprocess.run(command, capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "registration.zones.car: not a simple polygon" in lines[0]


def test_evaluate_scores_registration_and_writes_events_and_timeline(tmp_path):
    from wsn_fusion_ros.evaluate import evaluate
    result = evaluate(BAG, _params_with_zones(tmp_path, HALLWAY_ZONES), tmp_path / "out")
    for name in ("fused", "wsn"):
        score = result["registration"][name]
        assert score["false_registrations"] == score["missed_registrations"] == 0
        assert score["double_toggles"] == 0 and score["true_crossings"] == 1
        assert 0.0 < score["median_latency_s"] <= 1.5
    rows = list(csv.DictReader((tmp_path / "out" / "registration_events.csv").open()))
    assert [(r["filter"], r["event"]) for r in rows if r["filter"] == "fused"] == [
        ("fused", "outside"), ("fused", "boarded")]
    assert (tmp_path / "out" / "registration.png").stat().st_size > 1000
    # the same result as before for the filters themselves: registration only observes
    plain = evaluate(BAG, PARAMS, tmp_path / "plain")
    assert plain["fused"]["rmse_2d"] == result["fused"]["rmse_2d"]
    assert "registration" not in plain


def test_live_node_events_equal_evaluate(tmp_path):
    """The bundled bag replayed through fusion_node: registration/events and the latched state
    carry the same events, stamps and probabilities as evaluate's CSV."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, PointCloud2, Range

    from wsn_fusion_ros.bag import bagio
    from wsn_fusion_ros.evaluate import evaluate
    from wsn_fusion_ros.fusion_node import FusionNode

    params = _params_with_zones(tmp_path, HALLWAY_ZONES)
    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    types = {"/tags/tag_1/ranges": (Range, qos_profile_sensor_data),
             "/camera/detections": (PointCloud2, reliable),
             "/camera/camera_info": (CameraInfo, qos_profile_sensor_data)}
    context = rclpy.Context()
    rclpy.init(context=context, args=["--ros-args", "--params-file", str(params), "-p",
                                      "reorder_window:=0.0"])
    executor = SingleThreadedExecutor(context=context)
    fusion = FusionNode(context=context)
    peer = rclpy.create_node("peer", context=context)
    executor.add_node(fusion)
    executor.add_node(peer)
    try:
        events, wsn_events, states = [], [], []
        peer.create_subscription(DiagnosticArray, "registration/events", events.append, latched)
        peer.create_subscription(DiagnosticArray, "registration/wsn_events", wsn_events.append,
                                 latched)
        peer.create_subscription(DiagnosticArray, "registration/state", states.append,
                                 QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                                            durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
        publishers = {t: peer.create_publisher(cls, t, qos) for t, (cls, qos) in types.items()}
        _spin(executor, 0.5)
        assert states and states[0].status[0].message == UNKNOWN
        for message in bagio.read_messages(BAG, topics=types):
            publishers[message.topic].publish(bytes(bagio.TYPESTORE.serialize_cdr(
                message.msg, message.msgtype)))
            for _ in range(6):
                executor.spin_once(timeout_sec=0.005)
        _spin(executor, 0.5)
    finally:
        executor.shutdown()
        fusion.destroy_node()
        peer.destroy_node()
        rclpy.shutdown(context=context)
    evaluate(BAG, params, tmp_path / "out")
    rows = list(csv.DictReader((tmp_path / "out" / "registration_events.csv").open()))
    for name, received in (("fused", events), ("wsn", wsn_events)):
        offline = [(r["tag_id"], r["event"], r["crossing_stamp"], r["probability"],
                    r["stamp"]) for r in rows if r["filter"] == name and r["event"] != OUTSIDE]
        live = []
        for msg in received:
            values = {kv.key: kv.value for kv in msg.status[0].values}
            live.append((values["tag_id"], values["event"], values["crossing_stamp"],
                         values["probability"], values["confirmed_stamp"]))
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            assert stamp == pytest.approx(float(values["crossing_stamp"]), abs=1e-6)
        assert live == offline and len(live) == 1
    final = {kv.key: kv.value for kv in states[-1].status[0].values}
    assert states[-1].status[0].message == INSIDE and final["wsn_state"] == INSIDE
    # make demo's decoder of a recording of these topics gives evaluate's transitions
    from rclpy.serialization import serialize_message
    from wsn_fusion_ros.graph_demo import transitions_from_recording
    with bagio.BagWriter(tmp_path / "recorded") as writer:
        for topic, messages in (("/registration/events", events),
                                ("/registration/wsn_events", wsn_events),
                                ("/registration/state", states)):
            writer.add_topic(topic, "diagnostic_msgs/msg/DiagnosticArray")
            for k, msg in enumerate(messages):
                writer.write_raw(topic, serialize_message(msg), k)
    decoded = sorted((t.filter, t.tag_id, t.event, t.state, f"{t.crossing_stamp:.9f}")
                     for t in transitions_from_recording(tmp_path / "recorded"))
    assert decoded == sorted((r["filter"], r["tag_id"], r["event"], r["state"],
                              r["crossing_stamp"]) for r in rows)
    assert len(decoded) == 4


def test_event_rows_give_each_true_crossing_both_latencies_and_each_error():
    from wsn_fusion_ros.filter.registration import Transition
    from wsn_fusion_ros.registration_report import event_rows, score

    config = RegistrationConfig({"car": CAR}, ("car",))
    truth = {"tag_1": [(0.0, -1.0, 5.0), (9.9, -0.1, 5.0), (10.0, 0.5, 5.0), (20.0, 0.5, 5.0)]}

    def t(name, event, previous, state, stamp):
        return Transition("tag_1", name, event, previous, state, stamp - 0.5, 0.9, stamp)
    transitions = [t("fused", OUTSIDE, UNKNOWN, OUTSIDE, 0.5), t("fused", BOARDED, OUTSIDE, INSIDE, 11.2),
                   t("wsn", OUTSIDE, UNKNOWN, OUTSIDE, 0.5), t("wsn", BOARDED, OUTSIDE, INSIDE, 10.8),
                   t("wsn", ALIGHTED, INSIDE, OUTSIDE, 14.0), t("wsn", BOARDED, OUTSIDE, INSIDE, 15.0)]
    rows = event_rows(transitions, truth, config)
    assert [(round(stamp, 3), tag, what) for stamp, tag, what, _ in rows] == [
        (10.0, "tag_1", BOARDED), (14.0, "tag_1", "double_toggle (wsn)")]
    assert rows[0][3] == pytest.approx({"fused": 1.2, "wsn": 0.8})
    scores = score(transitions, truth, config)
    assert scores["wsn"]["double_toggles"] == 1 and scores["fused"]["double_toggles"] == 0
    assert scores["fused"]["median_latency_s"] == pytest.approx(1.2)
    missed = event_rows(transitions[:3], truth, config)
    assert missed[0][3] == {"fused": pytest.approx(1.2), "wsn": None}


def _spin(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


def test_tram_stop_scenario_people_and_params():
    from wsn_fusion_ros.sim.simulate import scenario_params
    from wsn_fusion_ros.sim.scenarios import SCENARIOS
    from wsn_fusion_ros.sim.tram import CAR_WIDTH

    for seed in (1, 2):
        scenario = SCENARIOS["tram_stop"](seed)
        assert 30 <= len(scenario.tag_ids) <= 60 and 30.0 <= scenario.duration - 14.0 <= 60.0
        params = scenario_params(scenario)["fusion_node"]["ros__parameters"]
        config = build_config({**{f"registration.zones.{k}": v
                                  for k, v in params["registration"]["zones"].items()},
                               "registration.interior": params["registration"]["interior"],
                               "registration.doors": params["registration"]["doors"],
                               **{f"anchors.{k}": v for k, v in params["anchors"].items()}},
                              require_camera=False).registration
        assert len(config.door_lines) == 4  # the four doors in the platform wall
        crossings = never = 0
        for person in scenario.people:
            if not person.tag_id:
                continue
            times = [t for t in np.arange(0.0, scenario.duration, 0.1) if person.present(t)]
            inside = [point_in_polygon(person.tag(t), config.zones["car"]) for t in times]
            changes = int(np.sum(np.diff(inside) != 0))
            crossings += changes
            assert changes <= 1
            if not any(inside):
                never += 1
                x = min(-person.tag(t)[0] for t in times)
                assert x >= 0.3 - 1e-9 or x < -CAR_WIDTH  # platform people 0.3 m from the wall
        assert crossings >= 10 and never >= 10
        assert all(x < CAR_WIDTH for x, _, _ in scenario.anchors.values())


def test_the_demo_reports_measurements_the_node_refused_as_late(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    from wsn_fusion_ros.bag import bagio
    from wsn_fusion_ros.graph_demo import late_counts

    def diagnostics(stale):
        values = [KeyValue(key="rejected_ranges.stamp_stale", value=str(stale)),
                  KeyValue(key="rejected_ranges.gated", value="7")]
        return DiagnosticArray(status=[DiagnosticStatus(name="fusion_node: tag_1", values=values)])
    with bagio.BagWriter(tmp_path / "recorded") as writer:
        writer.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for k, stale in enumerate((0, 12)):
            writer.write_raw("/diagnostics", serialize_message(diagnostics(stale)), k)
    assert late_counts(tmp_path / "recorded") == {"rejected_ranges.stamp_stale": 12}
