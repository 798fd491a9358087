"""bag_play / bag_record pure logic: pacing, topic selection, QoS adaptation and conversion,
the bagio raw reading they use, and the command-line errors that come before any ROS start."""
from __future__ import annotations

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability

from wsn_fusion_ros.bag import bag_play, bag_record, bagio
from wsn_fusion_ros.bag.bag_graph import from_profile, message_class, to_profile
from wsn_fusion_ros.cli import strip_ros_args
from wsn_fusion_ros.bag.bag_plan import (DEFAULT_DEPTH, Pacer, absolute_topic, adapted_qos,
                                     is_recorded_by_all, playback_start_ns, select_topics)

S = 1_000_000_000


def test_pacer_maps_log_times_to_wall_times_at_the_rate():
    pacer = Pacer(bag_start_ns=100 * S, wall_start=5.0, rate=10.0)
    assert pacer.due(100 * S) == 5.0
    assert pacer.due(102 * S) == pytest.approx(5.2)
    assert pacer.bag_time_ns(5.2) == 102 * S
    assert pacer.bag_time_ns(pacer.due(123_456_789_012)) == 123_456_789_012


def test_select_topics_all_requested_relative_and_unknown():
    recorded = ["/b", "/a/x"]
    assert select_topics(recorded, None) == ["/a/x", "/b"]
    assert select_topics(recorded, ["a/x", "/a/x"]) == ["/a/x"]
    assert absolute_topic("tags/tag_1/ranges") == "/tags/tag_1/ranges"
    with pytest.raises(ValueError, match="not in the bag: /c"):
        select_topics(recorded, ["/c", "/b"])
    assert select_topics(["/clock", "/b"], None) == ["/b"]  # the player publishes its own
    for bag_topics, requested in ((["/clock"], None), (["/clock", "/b"], ["/clock"]), ([], None)):
        with pytest.raises(ValueError, match="nothing to play"):
            select_topics(bag_topics, requested)


def test_playback_start_offset_within_the_bag():
    info = bagio.BagInfo(start_ns=10 * S, end_ns=12 * S, topics={})
    assert playback_start_ns(info, 0.0) == 10 * S
    assert playback_start_ns(info, 1.5) == 11 * S + S // 2
    for bad in (-0.1, 2.5):
        with pytest.raises(ValueError, match="--start-offset"):
            playback_start_ns(info, bad)


def test_adapted_qos_follows_rosbag2_rules():
    assert adapted_qos([]) == bagio.RELIABLE
    assert adapted_qos([bagio.SENSOR_DATA]) == bagio.SENSOR_DATA
    mixed = adapted_qos([bagio.RELIABLE, bagio.SENSOR_DATA, bagio.TRANSIENT_LOCAL])
    assert mixed.reliability == QosReliability.BEST_EFFORT
    assert mixed.durability == QosDurability.VOLATILE and mixed.depth == 10
    latched = adapted_qos([bagio.TRANSIENT_LOCAL, bagio.qos(True, True, depth=0)])
    assert latched.durability == QosDurability.TRANSIENT_LOCAL and latched.depth == 1
    assert adapted_qos([bagio.qos(True, depth=0)]).depth == DEFAULT_DEPTH


def test_qos_conversion_to_rclpy_and_back():
    for recorded in (bagio.SENSOR_DATA, bagio.RELIABLE, bagio.TRANSIENT_LOCAL):
        assert from_profile(to_profile(recorded)) == recorded
    profile = to_profile(bagio.TRANSIENT_LOCAL)
    assert profile.reliability == ReliabilityPolicy.RELIABLE
    assert profile.durability == DurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 1
    discovered = QoSProfile(history=HistoryPolicy.UNKNOWN, depth=0,  # as discovery reports it
                            reliability=ReliabilityPolicy.BEST_EFFORT)
    assert from_profile(discovered) == bagio.qos(reliable=False, depth=DEFAULT_DEPTH)


def test_recording_all_skips_housekeeping_and_hidden_topics():
    assert is_recorded_by_all("/tags/tag_1/ranges")
    for topic in ("/rosout", "/parameter_events", "/_hidden", "/ns/_private/x"):
        assert not is_recorded_by_all(topic)


def test_message_class_lookup():
    from sensor_msgs.msg import Range
    assert message_class("sensor_msgs/msg/Range") is Range
    for bad in ("sensor_msgs/msg/NoSuch", "no_such_pkg/msg/X", "Range"):
        with pytest.raises(ValueError, match="no message class"):
            message_class(bad)


def test_ros_args_are_dropped_from_own_arguments():
    assert strip_ros_args(["b", "--rate", "2", "--ros-args", "-r", "__node:=p"]) == ["b", "--rate", "2"]


def test_bag_info_and_read_raw(tmp_path):
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as String
    bag = tmp_path / "bag"
    with bagio.BagWriter(bag) as writer:
        writer.add_topic("/a", "std_msgs/msg/String", bagio.SENSOR_DATA)
        writer.add_topic("/b", "std_msgs/msg/String")
        for i in range(4):
            writer.write("/a" if i % 2 else "/b", String(data=str(i)), (10 + i) * S)
    info = bagio.bag_info(bag)
    assert (info.start_ns, info.end_ns) == (10 * S, 13 * S + 1)
    assert info.topics["/a"] == bagio.TopicInfo("/a", "std_msgs/msg/String", (bagio.SENSOR_DATA,))
    raw = list(bagio.read_raw(bag, ["/a"], start_ns=12 * S))
    assert [(m.topic, m.log_time_ns) for m in raw] == [("/a", 13 * S)]
    decoded = bagio.TYPESTORE.deserialize_cdr(raw[0].data, "std_msgs/msg/String")
    assert decoded.data == "3"
    assert list(bagio.read_raw(bag, ["/none"])) == []


@pytest.mark.parametrize("main, argv, message", [
    (bag_play.main, ["--rate", "0", "BAG"], "--rate must be > 0"),
    (bag_play.main, ["--start-offset", "99", "BAG"], "--start-offset 99"),
    (bag_play.main, ["--topics", "/nope", "--", "BAG"], "not in the bag: /nope"),
    (bag_play.main, ["BAG/missing"], "not a readable rosbag2 bag"),
    (bag_record.main, ["-o", "NEW"], "either --all or one or more topics"),
    (bag_record.main, ["-o", "NEW", "--all", "/x"], "either --all or one or more topics"),
    (bag_record.main, ["-o", "BAG", "/x"], "already exists"),
])
def test_bad_arguments_end_in_one_line_and_exit_2(main, argv, message, tmp_path, capsys):
    bag = tmp_path / "bag"
    with bagio.BagWriter(bag) as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
    argv = [a.replace("BAG", str(bag)).replace("NEW", str(tmp_path / "new")) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and message in err and err.startswith(main.__module__.rsplit(".", 1)[1] + ": error: ")


@pytest.mark.parametrize("main, argv", [(bag_play.main, []), (bag_play.main, ["b", "--rate", "x"]),
                                        (bag_record.main, ["/x"]), (bag_record.main, ["--bogus"])])
def test_usage_errors_end_in_one_line_and_exit_2(main, argv, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.splitlines()) == 1 and ": error: " in err


def test_help(capsys):
    for main in (bag_play.main, bag_record.main):
        with pytest.raises(SystemExit) as stop:
            main(["--help"])
        assert stop.value.code == 0
    out = capsys.readouterr().out
    assert "--start-offset" in out and "--all" in out
