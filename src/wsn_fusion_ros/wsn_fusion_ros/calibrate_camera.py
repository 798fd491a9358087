"""`calibrate_camera`: a camera's pose in the map from a recorded walk of one or more tags.

The WSN-only track of every tag (the filter `evaluate` runs) gives the body centre at each camera
frame; module calibration.camera_pose finds which box is whose and the pose that projects the
track onto them. Output: the pose as a params fragment, its covariance, inliers, reprojection
RMSE, and a plot of the projected track over the boxes.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from people_detector.descriptor import fits

from . import cli
from .calibration.camera_pose import (BoxModel, Hypothesis, PoseFit, Sighting, distinct_poses,
                                      in_view, ransac_pose, refine_pose, track_in_image)
from .evaluation import BagData, check_ranges, load_bag, run_fusion
from .filter.camera import CameraModel
from .filter.image_tracks import BoxTracker
from .filter.motion import position, position_covariance
from .filter.smoother import rts_smooth
from .filter.lever_arm import walking_frames
from .filter.tracker import Estimate
from .params import (CAMERA_POSE_KEYS, MAIN_CAMERA, NODE_NAME, SPECS, CameraConfig, FusionConfig,
                     build_config, load_params_file)
from .plots import overlay_plot

PROG = "calibrate_camera"
SETTLE_S = 2.0  # s: a track's first estimates, before the filter has converged, are not used
MAX_GAP_S = 0.5  # s: a frame farther than this from the track's estimates on a side is not used
MIN_INLIERS = 30  # sightings that agree with the pose, below which the walk says too little
MAX_SIGMA_POSITION = 1.0  # m: a pose less certain than this (1 sigma) is refused as a guess
MAX_SIGMA_ANGLE_DEG = 5.0  # degrees
FIXED_LEVER_ARM_M = 1e-3  # m: the prior that holds a lever arm the params do not learn
MAX_RMSE_SIGMAS = 1.5  # box residuals beyond 1.5 box noises: the pose does not explain them
GATE_SIGMAS = 3.0  # RANSAC agreement gate, in standard deviations of the projected tag
RIVAL_CHI2 = 20.1  # 6 dof, 99.7 %: two fits this far apart (by their covariances) are two poses
RIVAL_SIGMAS = 3.0  # support counts closer than this many of their Poisson sigmas tie


class CalibrationError(RuntimeError):
    """The walk cannot determine the camera's pose (one-line reason)."""


def radio_config(flat: dict) -> FusionConfig:
    """The params' ranges-only config: anchors, tags and range settings; any camera pose ignored."""
    ranges_only = {k: v for k, v in flat.items()
                   if not k.startswith(("camera.", "cameras.", "registration."))}
    return build_config(ranges_only, require_camera=False)


def camera_settings(flat: dict) -> CameraConfig:
    """The params' camera.* settings that describe people and the detector, validated as
    fusion_node validates them, the schema's defaults where not given; never a pose (that is
    what is estimated)."""
    measurement = {k: v for k, v in flat.items()
                   if not k.startswith(("camera.", "cameras.", "registration."))
                   or (k.startswith("camera.") and k.split(".", 1)[1] not in CAMERA_POSE_KEYS)}
    return build_config({**measurement, "camera.enabled": True}, require_camera=False).camera


def wsn_tracks(config: FusionConfig, data: BagData) -> dict[str, list[Estimate]]:
    """Each tag's WSN-only estimates over the bag, as `evaluate` computes them, smoothed: a
    recording is calibrated after the fact, so each estimate may use the ranges after it too."""
    series, _ = run_fusion(config, {}, data)
    return {tag: rts_smooth(s["wsn"], config.process_noise_q) for tag, s in series.items()}


def track_at(estimates: list[Estimate], stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States (n, 4) and covariances (n, 4, 4) interpolated at stamps between the two nearest
    estimates; NaN where a side is farther than MAX_GAP_S or inside the first SETTLE_S."""
    times = np.array([e.stamp for e in estimates])
    states = np.array([e.x[:4] for e in estimates])
    covariances = np.array([e.P[:4, :4] for e in estimates])
    after = np.clip(np.searchsorted(times, stamps), 1, len(times) - 1)
    before = after - 1
    span = np.maximum(times[after] - times[before], 1e-9)
    weight = np.clip((stamps - times[before]) / span, 0.0, 1.0)

    def between(values: np.ndarray) -> np.ndarray:
        w = weight.reshape(-1, *([1] * (values.ndim - 1)))
        return (1.0 - w) * values[before] + w * values[after]
    x, P = between(states), between(covariances)
    bad = ((stamps - times[before] > MAX_GAP_S) | (times[after] - stamps > MAX_GAP_S)
           | (stamps < times[0] + SETTLE_S) | (stamps > times[-1]))
    x[bad] = np.nan
    return x, P


def sightings_of(camera_frame: str, data: BagData, tracks: dict[str, list[Estimate]],
                 lens: CameraModel, settings: CameraConfig) -> list[Sighting]:
    """One Sighting per (frame of the camera with a usable box, tag with a track then). The
    tag's spread around its carrier's body: lever_arm_sway while walking (the arm itself is
    fitted), sigma_tag_offset standing (the arm's direction is unknown). Each box carries its
    image track, the camera's boxes linked frame to frame as fusion_node links them (with their
    appearance descriptors where the bag has them)."""
    frames = []
    linker = BoxTracker(settings.track_max_gap)
    for stamp, boxes, frame_id, appearance in data.frames:
        if frame_id != camera_frame:
            continue
        keep = np.array([b.score >= settings.min_score and b.height > 0 for b in boxes], dtype=bool)
        kept = [b for b, ok in zip(boxes, keep) if ok]
        if kept:
            looks = appearance[keep] if appearance is not None and fits(appearance, len(boxes)) \
                else None
            frames.append((stamp, kept, np.array(linker.update(stamp, kept, looks).ids)))
    if not frames:
        return []
    stamps = np.array([stamp for stamp, _, _ in frames])
    bias = np.asarray(settings.box_centre_bias, dtype=float)
    sightings = []
    for tag, estimates in tracks.items():
        if len(estimates) < 2:
            continue
        states, covariances = track_at(estimates, stamps)
        known = ~np.isnan(states[:, 0])
        walking = np.zeros((len(stamps), 2, 2))
        walking[known] = walking_frames(states[known], covariances[known])
        for (stamp, boxes, image_tracks), x, P, W in zip(frames, states, covariances, walking):
            if np.isnan(x[0]):
                continue
            spread = settings.lever_arm_sway if W.any() else settings.sigma_tag_offset
            covariance = np.zeros((3, 3))
            covariance[:2, :2] = position_covariance(P) + spread**2 * np.eye(2)
            heights = np.array([b.height for b in boxes], dtype=float)
            centres = np.array([(b.u, b.v) for b in boxes], dtype=float) - heights[:, None] * bias
            sightings.append(Sighting(stamp, tag, np.array([*position(x), 0.0]), covariance, W,
                                      lens.undistort(centres), heights, image_tracks))
    return sightings


def calibrate(camera_frame: str, data: BagData, tracks: dict[str, list[Estimate]],
              settings: CameraConfig, seed: int = 0, start: tuple | None = None
              ) -> tuple[PoseFit, list[Sighting]]:
    """The pose of the camera whose detections carry `camera_frame` (refined from `start`,
    (position, quaternion x, y, z, w), where given); CalibrationError when the walk does not
    determine it."""
    if camera_frame not in data.camera_infos:
        raise CalibrationError(f"{camera_frame}: no usable sensor_msgs/CameraInfo in the bag "
                               "(the intrinsics come from it)")
    lens = _lens(data, camera_frame)
    return fit_pose(camera_frame, lens, sightings_of(camera_frame, data, tracks, lens, settings),
                    settings, seed, start)


def fit_pose(camera_frame: str, lens: CameraModel, sightings: list[Sighting],
             settings: CameraConfig, seed: int = 0, start: tuple | None = None
             ) -> tuple[PoseFit, list[Sighting]]:
    """The pose the sightings determine, and the sightings it puts in view: RANSAC's best
    hypothesis (or the pose `start`, (position, quaternion x, y, z, w), where given: no search,
    no rivals) refined and checked (check_fit). Its rivals (RANSAC's next distinct hypotheses)
    are refined too; one that passes the checks with as many frames agreeing, or fewer by no
    more than RIVAL_SIGMAS Poisson sigmas of the two counts, at a pose the two fits'
    covariances cannot join (_two_poses), means the walk fits more than one pose:
    CalibrationError rather than RANSAC's pick. Many tags about, most out of view, let a
    wrong pose find boxes for some of them (tram_stop seed 2: 33 m off, facing the wrong way,
    RMSE 3.8 px, against 591 frames for the true one's basin)."""
    if len(sightings) < MIN_INLIERS:
        raise CalibrationError(f"{camera_frame}: {len(sightings)} frames with boxes while a tag "
                               f"is tracked; at least {MIN_INLIERS} are needed")
    if start is not None:
        hypotheses = [Hypothesis(Rotation.from_quat(start[1]).as_matrix(),
                                 np.asarray(start[0], dtype=float), math.inf)]
    else:
        hypotheses = ransac_pose(lens.K, sightings, settings.person_height,
                                 _gates(lens, sightings, settings), np.random.default_rng(seed))
    if not hypotheses or hypotheses[0].score < MIN_INLIERS:
        raise CalibrationError(f"{camera_frame}: no pose agrees with {MIN_INLIERS} frames "
                               "(is the tag in this camera's view?)")
    fit, used = _refined(hypotheses[0], lens, sightings, settings)
    check_fit(camera_frame, fit, settings)
    for rival in hypotheses[1:]:
        other, _ = _refined(rival, lens, sightings, settings)
        try:
            check_fit(camera_frame, other, settings)
        except CalibrationError:
            continue
        tie = fit.inliers - RIVAL_SIGMAS * math.sqrt(fit.inliers + other.inliers)
        if other.inliers >= tie and _two_poses(fit, other):
            raise CalibrationError(
                f"{camera_frame}: the walk fits more than one pose (at {_at(fit)} and "
                f"{_at(other)}, {fit.inliers} and {other.inliers} frames agreeing), and the "
                "tags in view cannot tell which; walk one tag through the view alone")
    return fit, used


def _refined(hypothesis: Hypothesis, lens: CameraModel, sightings: list[Sighting],
             settings: CameraConfig) -> tuple[PoseFit, list[Sighting]]:
    """The pose refined from a first one over the sightings it puts in view, and those."""
    R, origin = hypothesis.world_from_optical, hypothesis.origin
    seen = [sightings[i] for i in in_view(lens.K, R, origin, sightings, settings.person_height)]
    return refine_pose(lens.K, seen, R, origin, box_model(settings)), seen


def _two_poses(a: PoseFit, b: PoseFit) -> bool:
    """Whether two fits are different poses: as far apart as distinct hypotheses
    (camera_pose.distinct_poses; nearer, two refinements of one pose that settled on other
    boxes) and beyond what their covariances join (RIVAL_CHI2 on the squared Mahalanobis
    distance of position and rotation vector, by the sum of the covariances)."""
    if not distinct_poses(*(Hypothesis(Rotation.from_quat(f.orientation).as_matrix(), f.position,
                                       f.inliers) for f in (a, b))):
        return False
    turn = (Rotation.from_quat(a.orientation) * Rotation.from_quat(b.orientation).inv()).as_rotvec()
    difference = np.concatenate([a.position - b.position, turn])
    return float(difference @ np.linalg.solve(a.covariance + b.covariance, difference)) > RIVAL_CHI2


def _at(fit: PoseFit) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in fit.position) + ") m"


def _lens(data: BagData, camera_frame: str) -> CameraModel:
    """The camera's intrinsics and distortion from its CameraInfo (the pose is not used)."""
    K, D = data.camera_infos[camera_frame]
    return CameraModel.from_pose(K, D, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def box_model(settings: CameraConfig) -> BoxModel:
    """How boxes are taken: the params' person and detector, the fused filter's prior on the
    lever arm (lever_arm_sigma 0, not learned there: held at zero here) and the carry offset
    while standing (sigma_tag_offset)."""
    return BoxModel(settings.person_height, settings.sigma_pixels,
                    max(settings.lever_arm_sigma, FIXED_LEVER_ARM_M), settings.sigma_tag_offset)


def _gates(lens: CameraModel, sightings: list[Sighting], settings: CameraConfig
           ) -> np.ndarray:
    """RANSAC gate per sighting (pixels): GATE_SIGMAS of the box noise and of the radio's
    position error seen at the depth the box height implies."""
    depth = np.array([lens.focal_length * settings.person_height / np.median(s.heights)
                      for s in sightings])
    sigma_xy = np.array([math.sqrt(np.trace(s.covariance) / 2) for s in sightings])
    return GATE_SIGMAS * np.hypot(settings.sigma_pixels, lens.focal_length * sigma_xy / depth)


def check_fit(camera_frame: str, fit: PoseFit, settings: CameraConfig) -> None:
    """CalibrationError when a fit does not determine the pose: too few frames agree, the
    boxes do not fit it, or its sigma is beyond what a pose is worth."""
    if fit.inliers < MIN_INLIERS:
        raise CalibrationError(f"{camera_frame}: only {fit.inliers} frames agree with the pose; "
                               f"at least {MIN_INLIERS} are needed")
    if fit.reprojection_rmse > MAX_RMSE_SIGMAS * settings.sigma_pixels:
        raise CalibrationError(
            f"{camera_frame}: the boxes fit no pose the radio allows (reprojection RMSE "
            f"{fit.reprojection_rmse:.1f} px against sigma_pixels {settings.sigma_pixels:g}; "
            "many tags out of view among many people?)")
    position, angles = fit.sigma_position.max(), fit.sigma_angles_deg.max()
    if not (position <= MAX_SIGMA_POSITION and angles <= MAX_SIGMA_ANGLE_DEG):
        raise CalibrationError(
            f"{camera_frame}: the walk does not determine the pose (sigma {position:.2f} m, "
            f"{angles:.1f} deg; walk across the view, not only along the optical axis)")


def fragment(camera_name: str, camera_frame: str, fit: PoseFit) -> dict:
    """The params (ros__parameters body, as a dict) that set the camera's pose."""
    pose = {"frame_id": camera_frame, "position": [round(float(v), 4) for v in fit.position],
            "orientation": [round(float(v), 6) for v in fit.orientation]}
    return {"camera": pose} if camera_name == MAIN_CAMERA else {"cameras": {camera_name: pose}}


def camera_name_of(camera_frame: str, flat: dict, topics: dict[str, str]) -> str:
    """The params name of a camera: the one the params give that frame id, else the namespace of
    its detections topic (`<name>/detections`)."""
    if flat.get("camera.frame_id", SPECS["camera.frame_id"].default) == camera_frame:
        return MAIN_CAMERA
    for key, value in flat.items():
        if key.startswith("cameras.") and key.endswith(".frame_id") and value == camera_frame:
            return key.split(".")[1]
    namespace = topics.get(camera_frame, "").strip("/").rsplit("/", 1)[0]
    return namespace or MAIN_CAMERA


def params_pose(camera_name: str, flat: dict) -> tuple[list, list] | None:
    """The pose the params file gives the camera (position, orientation), or None."""
    prefix = "camera." if camera_name == MAIN_CAMERA else f"cameras.{camera_name}."
    position, orientation = flat.get(prefix + "position"), flat.get(prefix + "orientation")
    return (position, orientation) if position is not None and orientation is not None else None


def report(fit: PoseFit, sightings: list[Sighting], given: tuple[list, list] | None) -> dict:
    """What the fit says, as JSON-ready values; against the params' own pose where given."""
    result = {
        "position": fit.position.round(4).tolist(),
        "orientation": fit.orientation.round(6).tolist(),
        "sigma_position_m": fit.sigma_position.round(4).tolist(),
        "sigma_angles_deg": fit.sigma_angles_deg.round(3).tolist(),
        "covariance": fit.covariance.tolist(), "inliers": fit.inliers, "sightings": len(sightings),
        "reprojection_rmse_px": round(fit.reprojection_rmse, 2),
        "lever_arms_m": dict(zip(dict.fromkeys(s.track for s in sightings),
                                 fit.lever_arms.round(3).tolist()))}
    if given is not None:
        position_error, angle_error = pose_difference(fit.position, fit.orientation, *given)
        result["against_params"] = {"position_m": round(position_error, 4),
                                    "angle_deg": round(angle_error, 3)}
    return result


def pose_difference(position_a, orientation_a, position_b, orientation_b) -> tuple[float, float]:
    """Distance (m) and rotation angle (degrees) between two poses (position, quaternion x, y,
    z, w)."""
    rotation = Rotation.from_quat(orientation_a) * Rotation.from_quat(orientation_b).inv()
    return (float(np.linalg.norm(np.subtract(position_a, position_b))),
            float(np.degrees(rotation.magnitude())))


class Outcome(NamedTuple):
    """One camera's calibration: its params name, the pose the params give it (None: none), and
    the fit with its sightings, or why it was refused."""

    name: str
    given: tuple[list, list] | None
    fit: PoseFit | None
    sightings: list[Sighting]
    refused: str = ""


def calibrate_bag(bag: Path, flat: dict, camera: str | None = None, seed: int = 0,
                  from_params: bool = False) -> tuple[BagData, CameraConfig, dict[str, Outcome]]:
    """Calibrate every camera of the bag (or the one whose frame id or name is `camera`), from
    the pose the params give it with `from_params`: the bag's data, the detector settings and
    each camera frame's Outcome. CalibrationError when the bag has no such camera."""
    config, settings = radio_config(flat), camera_settings(flat)
    data = load_bag(bag, config.tag_ids)
    check_ranges(bag, config, data)
    frames = sorted({frame_id for _, _, frame_id, _ in data.frames})
    names = {frame: camera_name_of(frame, flat, data.detection_topics) for frame in frames}
    if camera is not None:
        frames = [f for f in frames if camera in (f, names[f])]
        if not frames:
            raise CalibrationError(f"--camera {camera}: the bag has no detections of it (it has "
                                   f"{', '.join(f'{names[f]} ({f})' for f in names) or 'none'})")
    if not frames:
        raise CalibrationError(f"{bag}: no detections "
                               "(sensor_msgs/PointCloud2 <camera>/detections)")
    tracks = wsn_tracks(config, data)
    outcomes = {}
    for frame in frames:
        given = params_pose(names[frame], flat)
        try:
            if from_params and given is None:
                raise CalibrationError(f"{frame}: --from-params, but the params give "
                                       f"{names[frame]} no position and orientation")
            fit, sightings = calibrate(frame, data, tracks, settings, seed,
                                       given if from_params else None)
        except CalibrationError as error:
            outcomes[frame] = Outcome(names[frame], given, None, [], str(error))
            continue
        outcomes[frame] = Outcome(names[frame], given, fit, sightings)
    return data, settings, outcomes


def run(bag: Path, params_file: Path, output: Path, camera: str | None = None,
        seed: int = 0, from_params: bool = False) -> dict:
    """calibrate_bag, then write the params fragment to `output`, `<output stem>.json` and a
    plot per camera beside it. Returns the JSON report; CalibrationError when no camera could
    be calibrated."""
    data, settings, outcomes = calibrate_bag(bag, load_params_file(params_file), camera, seed,
                                             from_params)
    body, cameras, refused = {}, {}, {}
    for frame, (name, given, fit, sightings, why) in outcomes.items():
        if fit is None:
            refused[frame] = why
            continue
        _merge(body, fragment(name, frame, fit))
        cameras[frame] = report(fit, sightings, given) | {"name": name}
        _plot(output.with_name(f"{output.stem}_{name}.png"), data, frame, fit, sightings,
              settings, f"{bag.name}: {name} ({frame})")
    result = {"cameras": cameras, "refused": refused}
    if not cameras:
        raise CalibrationError("; ".join(refused.values()))
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(_comments(cameras) + yaml.safe_dump(
        {NODE_NAME: {"ros__parameters": body}}, sort_keys=False, default_flow_style=None))
    output.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def _plot(path: Path, data: BagData, frame: str, fit: PoseFit, sightings: list[Sighting],
          settings: CameraConfig, title: str) -> None:
    lens = _lens(data, frame)
    boxes = np.concatenate([s.pixels for s in sightings])
    taken = np.array([s.pixels[k] for s, k in zip(sightings, fit.chosen) if k is not None])
    path.parent.mkdir(parents=True, exist_ok=True)
    overlay_plot(path, boxes, taken.reshape(-1, 2),
                 track_in_image(lens.K, sightings, fit, box_model(settings)), title)


def _merge(into: dict, fragment_body: dict) -> None:
    for key, value in fragment_body.items():
        if isinstance(value, dict):
            into.setdefault(key, {}).update(value)
        else:
            into[key] = value


def _comments(cameras: dict) -> str:
    lines = [f"# {PROG}: {c['name']}: sigma position {c['sigma_position_m']} m, angles "
             f"{c['sigma_angles_deg']} deg; {c['inliers']} of {c['sightings']} frames agree, "
             f"reprojection RMSE {c['reprojection_rmse_px']} px" for c in cameras.values()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    parser = cli.parser(PROG, "Estimate each camera's pose in the map from a recorded walk of one "
                        "or more tags (ranges, detections, camera_info); writes the pose as a "
                        "params fragment, a JSON report (covariance, inliers, reprojection RMSE) "
                        "and a plot of the projected track over the boxes per camera.")
    parser.add_argument("bag", type=Path, help="rosbag2 bag folder or file (MCAP or sqlite3)")
    parser.add_argument("--params-file", type=Path, required=True, help="fusion params YAML "
                        "(anchors and tags; a camera's pose in it is ignored unless "
                        "--from-params)")
    parser.add_argument("--camera", help="only this camera (its name or optical frame id)")
    parser.add_argument("--output", type=Path, default=Path("camera_pose.yaml"),
                        help="params fragment to write (default camera_pose.yaml); the report "
                        "<stem>.json and plots <stem>_<camera>.png go beside it")
    parser.add_argument("--seed", type=int, default=0, help="seed of the RANSAC draws")
    parser.add_argument("--from-params", action="store_true", help="refine the pose the params "
                        "file gives each camera instead of searching for one (a camera mounted "
                        "about where the plan says, or bumped since); the same checks apply")
    args = parser.parse_args(cli.strip_ros_args(sys.argv[1:] if argv is None else argv))

    def body() -> None:
        result = run(args.bag, args.params_file, args.output, args.camera, args.seed,
                     args.from_params)
        for frame, camera in result["cameras"].items():
            print(f"{camera['name']} ({frame}): position {camera['position']} orientation "
                  f"{camera['orientation']}; sigma {camera['sigma_position_m']} m "
                  f"{camera['sigma_angles_deg']} deg; {camera['inliers']}/{camera['sightings']} "
                  f"frames, RMSE {camera['reprojection_rmse_px']} px")
        for frame, reason in result["refused"].items():
            print(f"{PROG}: refused {reason}", file=sys.stderr)
        print(f"wrote {args.output}")

    return cli.run(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
