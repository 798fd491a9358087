"""The parameter reference (docs/parameters.md) cannot drift from what the nodes declare."""
from __future__ import annotations

import dataclasses
import importlib.util
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import rclpy

from driver_support import make_driver
from people_detector import ssd
from people_detector.detector_node import PeopleDetectorNode
from people_detector.video_source_node import VideoSourceNode
from wsn_fusion_ros import params as fusion_params
from wsn_fusion_ros.fusion_node import FusionNode

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "parameters.md"
spec = importlib.util.spec_from_file_location("parameters_reference",
                                              ROOT / "tools" / "parameters_reference.py")
reference = importlib.util.module_from_spec(spec)
spec.loader.exec_module(reference)
ROS_OWN = {"use_sim_time", "start_type_description_service"}


def documented(section: str) -> set[str]:
    """The parameter names of one `## <node> (...)` section of docs/parameters.md."""
    text = REFERENCE.read_text()
    body = text.split(f"## {section} (", 1)[1].split("\n## ", 1)[0]
    return {name.replace("&lt;", "<").replace("&gt;", ">")
            for name in re.findall(r"^\| `([^`]+)` \|", body, re.M)}


def as_pattern(name: str) -> str:
    """A user-named parameter as the reference names it (anchors.anchor_1 -> anchors.<frame_id>)."""
    for pattern in fusion_params.PATTERN_SCHEMA:
        prefix = pattern.name.split("<", 1)[0]
        if name.startswith(prefix):
            return pattern.name
    return name


def test_reference_is_current():
    assert REFERENCE.read_text() == reference.render(), "docs/parameters.md is stale: run make docs"


def test_a_parameter_added_without_regenerating_makes_it_stale(monkeypatch):
    added = dataclasses.replace(fusion_params.SCHEMA[0], name="new_setting")
    monkeypatch.setattr(fusion_params, "SCHEMA", fusion_params.SCHEMA + (added,))
    text = reference.render()
    assert "`new_setting`" in text and text != REFERENCE.read_text()


def test_reference_rows_carry_unit_valid_and_default():
    rows = {row.name: row for row in reference.fusion_rows()}
    assert rows["range_errors.correlated_time"][1:5] == ("float", "1.0", "s", "> 0")
    assert rows["camera.sigma_pixels"].unit == "px"
    assert rows["anchors.<frame_id>"].default == "required"
    assert "`ssd_input_width_px` | int | `380` | px | an integer in [32, 4096]" in REFERENCE.read_text()


@pytest.fixture
def context():
    context = rclpy.Context()
    rclpy.init(context=context, args=["--ros-args", "--params-file",
                                      str(ROOT / "bags" / "hallway_two_cameras.yaml"),
                                      "-p", "registration.zones.interior:=[0.0, 0.0, 1.0, 0.0, 1.0, 1.0]"])
    yield context
    rclpy.shutdown(context=context)


def declared(node) -> set[str]:
    names = {name for name in node._parameters if name not in ROS_OWN}
    node.destroy_node()
    return names


def test_every_parameter_fusion_node_declares_is_documented(context):
    names = declared(FusionNode(context=context))
    assert {"anchors.anchor_1", "cameras.far_camera.position", "registration.zones.interior"} <= names
    assert {as_pattern(name) for name in names} <= documented("fusion_node")


def test_every_parameter_the_driver_declares_is_documented(context):
    driver = make_driver(context, port="loop://")
    driver.close()
    names = declared(driver)
    assert "dialect" in names and names <= documented("ranging_driver")


def test_every_parameter_the_detector_nodes_declare_is_documented(context, tmp_path, monkeypatch):
    monkeypatch.setenv(ssd.CACHE_ENV, str(tmp_path / "cache"))
    detector = PeopleDetectorNode(context=context)
    detector._stop.set()
    names = declared(detector)
    assert "ssd_score_threshold" in names and names <= documented("people_detector")
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 5.0, (64, 48))
    writer.write(np.zeros((48, 64, 3), np.uint8))
    writer.release()
    source = VideoSourceNode(context=context, parameter_overrides=[
        rclpy.parameter.Parameter("source", value=str(video))])
    names = declared(source)
    assert "jpeg_quality" in names and names <= documented("video_source")


DOC_PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def paragraphs(text: str) -> list[list[str]]:
    """Runs of consecutive prose lines (code blocks and tables left out; a list item is its own
    run)."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    runs, run = [], []
    for line in text.splitlines() + [""]:
        prose = line.strip() and not line.lstrip().startswith(("|", "#"))
        if run and (not prose or re.match(r"\s*(- |\d+\. )", line)):
            runs.append(run)
            run = []
        if prose:
            run.append(line)
    return runs


def test_readme_is_a_short_start_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    headings = re.findall(r"^## (.+)$", text, re.M)
    assert headings[:4] == ["The two commands", "Running it on real hardware", "Topics", "Results"]
    for page in re.findall(r"\(docs/([a-z-]+\.md)\)", text):
        assert (ROOT / "docs" / page).is_file(), page


@pytest.mark.parametrize("page", DOC_PAGES, ids=lambda p: p.name)
def test_no_long_paragraph_and_no_history(page):
    text = page.read_text()
    assert max(len(run) for run in paragraphs(text)) <= 12
    assert not re.search(r"\d\s*(→|->)\s*\d", text), "before -> after figures go to CHANGELOG.md"
    assert not re.search(r"previous release|release before|since issue \d", text, re.I)


def test_paragraph_counter_sees_prose_only():
    text = "a\nb\n\n| t |\n|---|\n\n```bash\nx\ny\n```\nc\n- d\n  e\n- f\n"
    assert paragraphs(text) == [["a", "b"], ["c"], ["- d", "  e"], ["- f"]]
