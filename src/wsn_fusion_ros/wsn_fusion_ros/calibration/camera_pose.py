"""A camera's pose in the map from a tagged walk: radio positions against person boxes.

Each `Sighting` is one camera frame at which the radio knows where a tag is (with its
covariance); the frame's boxes are candidates, and which of them (if any) is the tag's is
unknown. The pose is found in two steps:
1. `ransac_pose`: hypotheses from three sightings of one tag, each with one of its boxes, lifted
   to camera coordinates by the box height (a person of known height at depth Z is f H / Z
   pixels tall) and aligned to the radio points (Kabsch); the hypotheses with the most support
   (MSAC, a box backing one tag at most) are kept, the best and its best distinct rivals. No
   initial guess, any number of people in view.
2. `refine_pose`: a bundle adjustment of the box centres (Eq. 14; the midpoint of the projected
   head and feet) over the pose, each tag's lever arm (prior `lever_arm_prior`) and, per
   sighting, the radio's error (prior: its covariance), the boxes of each frame assigned to its
   tags anew at each pass, by how near each box's image track (module filter.image_tracks)
   stays to the tag; from the third pass on, a track that strays is not the tag's. The pose's
   covariance is the Gauss-Newton one with the radio errors eliminated (Schur complement),
   inflated by the residuals' correlation in time, plus what the carriers' offsets from their
   tags while standing do to the pose: each stand keeps one offset throughout (the tag in a
   hand, the person facing one way), which the fit takes as fresh noise in every sighting (a
   Schmidt consider term, `stand_covariance`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
from scipy.optimize import least_squares, linear_sum_assignment
from scipy.sparse import coo_matrix, csr_matrix
from scipy.spatial.transform import Rotation

from ..filter.camera import CameraModel

RANSAC_HYPOTHESES = 4000
RANSAC_BATCH = 100
RIVALS = 3  # distinct hypotheses kept beside the best (a walk may fit more than one pose)
DISTINCT_M, DISTINCT_DEG = 1.0, 10.0  # hypotheses this far apart are distinct
SCORED_SIGHTINGS = 2000  # a hypothesis is scored on at most this many sightings, drawn at random
MIN_SAMPLE_SPREAD_S, MAX_SAMPLE_SPREAD_S = 1.0, 5.0  # s between a hypothesis' sightings
TAG_KEY_S = 1e7  # s: apart on one axis, the sightings of two tags never mix
VIEW_MARGIN = 0.25
RIGID_DRAWS = 20  # triples drawn per hypothesis kept: most are no rigid motion
RIGID_TOLERANCE, RIGID_SLACK_M = 0.2, 0.8
HEIGHT_GATE = 0.4  # |log(box height / the height a person at the depth would have)| that agrees
INLIER_CHI2 = 11.8  # 2 dof, 99.7 %: a box this close (whitened) is the tag's
TRACK_PRIOR_FRAMES = 3.0  # a track's cost starts as this many sightings at half INLIER_CHI2
TRACK_GATE = 3.0  # a track whose cost is beyond this is someone else's (2 dof: 2 on average)
OUTSIDE = 1e12  # assignment cost of a pair beyond the gate
REFINE_PASSES = 4
PASS_EVALUATIONS = 200  # a fit converges in 20 (hallway, crowd); boxes that fit no pose take 1000s
LOOSE_PASSES = 2  # the first passes take any box near the tag: the first pose is rough
MIN_USED = 6  # sightings below which the pose is not fitted
ROBUST_SCALE = 2.0  # whitened residual beyond which soft-L1 turns linear
STAND_GAP_S = 2.0  # s without a sighting of the tag that ends a stand (it may turn meanwhile)


class Hypothesis(NamedTuple):
    """A first pose and the MSAC support of the sightings for it."""

    world_from_optical: np.ndarray  # (3, 3)
    origin: np.ndarray  # (3,) m
    score: float


class Sighting(NamedTuple):
    """A camera frame at which the radio knows where a tag's carrier stands."""

    stamp: float  # s
    track: str  # whose radio track (the tag id): residuals correlate along one track
    ground: np.ndarray  # (3,) where the tag is over the ground: world x, y and 0, m
    covariance: np.ndarray  # (3, 3) m^2
    walking_frame: np.ndarray  # (2, 2) columns ahead and left (filter.lever_arm), 0 standing
    pixels: np.ndarray  # (k, 2) undistorted box centres, pixels
    heights: np.ndarray  # (k,) box heights, pixels
    image_tracks: np.ndarray  # (k,) each box's image track id (filter.image_tracks)


@dataclass(frozen=True)
class PoseFit:
    """A camera pose with what supports it."""

    position: np.ndarray  # (3,) optical frame origin in the world, m
    orientation: np.ndarray  # (4,) quaternion x, y, z, w of the optical frame in the world
    covariance: np.ndarray  # (6, 6): position (m) then rotation vector (rad), world axes
    inliers: int  # sightings whose chosen box agrees with the pose
    reprojection_rmse: float  # pixels, over the inliers
    chosen: list[int | None]  # per sighting: the index of its box that is the tag's, or None
    lever_arms: np.ndarray  # (tags, 2): each tag's carrier stands this far ahead, left of it, m

    @property
    def sigma_position(self) -> np.ndarray:
        """Standard deviations of the position (x, y, z), m."""
        return np.sqrt(np.diag(self.covariance)[:3])

    @property
    def sigma_angles_deg(self) -> np.ndarray:
        """Standard deviations of the small rotations about world x, y, z, degrees."""
        return np.degrees(np.sqrt(np.diag(self.covariance)[3:]))


def lift_boxes(K: np.ndarray, pixels: np.ndarray, heights: np.ndarray, person_height: float
               ) -> np.ndarray:
    """Camera-frame points (k, 3) of box centres at the depth their height implies, Z = f H / h."""
    depth = K[1, 1] * person_height / heights
    rays = np.column_stack([(pixels[:, 0] - K[0, 2]) / K[0, 0], (pixels[:, 1] - K[1, 2]) / K[1, 1],
                            np.ones(len(pixels))])
    return rays * depth[:, None]


def kabsch(camera_points: np.ndarray, world_points: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (b, 3, 3) world_from_optical and origins (b, 3) that best map camera points
    (b, n, 3) onto world points (b, n, 3) in least squares (Kabsch / Umeyama without scale)."""
    q_mean, p_mean = camera_points.mean(axis=1), world_points.mean(axis=1)
    cross = np.einsum("bni,bnj->bij", camera_points - q_mean[:, None],
                      world_points - p_mean[:, None])
    u, _, vt = np.linalg.svd(cross)
    sign = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", u, vt)))
    flip = np.ones((len(sign), 3))
    flip[:, 2] = sign
    rotation = np.einsum("bji,bj,bkj->bik", vt, flip, u)
    return rotation, p_mean - np.einsum("bij,bj->bi", rotation, q_mean)


def _padded(sightings: Sequence[Sighting]) -> tuple[np.ndarray, np.ndarray]:
    """Every sighting's candidate pixels (m, kmax, 2) and heights (m, kmax), NaN-padded."""
    width = max(len(s.pixels) for s in sightings)
    pixels = np.full((len(sightings), width, 2), np.nan)
    heights = np.full((len(sightings), width), np.nan)
    for i, s in enumerate(sightings):
        pixels[i, :len(s.pixels)] = s.pixels
        heights[i, :len(s.heights)] = s.heights
    return pixels, heights


def _project(K: np.ndarray, rotations: np.ndarray, origins: np.ndarray, points: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (b, m, 2) and depths (b, m) of world points (m, 3) under poses (b, ...)."""
    cam = np.einsum("bji,bmj->bmi", rotations, points[None] - origins[:, None])
    depth = cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * cam[..., 0] / depth + K[0, 2]
        v = K[1, 1] * cam[..., 1] / depth + K[1, 2]
    return np.stack([u, v], axis=-1), depth


def ransac_pose(K: np.ndarray, sightings: Sequence[Sighting], person_height: float,
                gate_pixels: np.ndarray, rng: np.random.Generator) -> list[Hypothesis]:
    """The hypothesis the sightings agree with best, then up to RIVALS others, each distinct
    (DISTINCT_M, DISTINCT_DEG) from those before it, by falling support. Each comes from three
    sightings of one tag a few seconds apart (a tag in view at one moment is likely in view a
    little later), each with one of its boxes at random. A sighting agrees when a box of the
    right size lies within its `gate_pixels` of the tag's projection, in front of the camera, by
    1 - (distance / gate)^2 (MSAC); a box agrees with one tag at most, so tags that a wrong pose
    throws onto the same person do not add up. Empty when no tag has such sightings."""
    stamps = np.array([s.stamp for s in sightings])
    tags = np.unique([s.track for s in sightings], return_inverse=True)[1]
    lifted = [lift_boxes(K, s.pixels, s.heights, person_height) for s in sightings]
    points = np.array([s.ground for s in sightings]) + np.array([0.0, 0.0, person_height / 2])
    scored = _scored_sightings(stamps, rng)
    candidates, heights = _padded([sightings[i] for i in scored])
    frame_of = np.unique(stamps[scored], return_inverse=True)[1]
    kept: list[Hypothesis] = []
    for _ in range(RANSAC_HYPOTHESES // RANSAC_BATCH):
        picks = _local_triples(stamps, tags, RIGID_DRAWS * RANSAC_BATCH, rng)
        if picks is None:
            return []
        camera_points = np.array([[lifted[i][rng.integers(len(lifted[i]))] for i in row]
                                  for row in picks])
        rigid = _rigid(camera_points, points[picks])
        if not rigid.any():
            continue
        camera_points, picks = camera_points[rigid][:RANSAC_BATCH], picks[rigid][:RANSAC_BATCH]
        rotations, origins = kabsch(camera_points, points[picks])
        score = _support(K, rotations, origins, points[scored], candidates, heights,
                         gate_pixels[scored], frame_of, person_height)
        kept = _distinct(kept + [Hypothesis(rotations[k], origins[k], float(score[k]))
                                 for k in np.argsort(-score)[:RIVALS + 1]])
    return kept


def _distinct(hypotheses: list[Hypothesis]) -> list[Hypothesis]:
    """The best hypothesis and, by falling score, each one distinct from all kept before it, up
    to RIVALS of them."""
    kept: list[Hypothesis] = []
    for h in sorted(hypotheses, key=lambda h: -h.score):
        if all(distinct_poses(h, k) for k in kept):
            kept.append(h)
        if len(kept) > RIVALS:
            break
    return kept


def distinct_poses(a: Hypothesis, b: Hypothesis) -> bool:
    """Whether two poses are DISTINCT_M or DISTINCT_DEG apart."""
    turn = Rotation.from_matrix(a.world_from_optical.T @ b.world_from_optical).magnitude()
    return bool(np.linalg.norm(a.origin - b.origin) > DISTINCT_M
                or np.degrees(turn) > DISTINCT_DEG)


def _rigid(camera_points: np.ndarray, world_points: np.ndarray) -> np.ndarray:
    """Which triples (b, 3, 3) are as far apart in the camera as in the world, within what the
    box heights (RIGID_TOLERANCE of the depth) and the radio (RIGID_SLACK_M) allow: only those
    can be one rigid motion."""
    pairs = ([0, 1, 2], [1, 2, 0])
    camera = np.linalg.norm(camera_points[:, pairs[0]] - camera_points[:, pairs[1]], axis=-1)
    world = np.linalg.norm(world_points[:, pairs[0]] - world_points[:, pairs[1]], axis=-1)
    depth = 0.5 * (camera_points[:, pairs[0], 2] + camera_points[:, pairs[1], 2])
    return np.all(np.abs(camera - world) < RIGID_TOLERANCE * depth + RIGID_SLACK_M, axis=1)


def _support(K: np.ndarray, rotations: np.ndarray, origins: np.ndarray, points: np.ndarray,
             candidates: np.ndarray, heights: np.ndarray, gates: np.ndarray,
             frame_of: np.ndarray, person_height: float) -> np.ndarray:
    """Each pose's support by the scored sightings (see ransac_pose)."""
    pixels, depth = _project(K, rotations, origins, points)
    distance = np.linalg.norm(pixels[:, :, None, :] - candidates[None], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        size = np.abs(np.log(heights[None] * depth[:, :, None] / (K[1, 1] * person_height)))
        support = 1.0 - (distance / gates[None, :, None]) ** 2
    support[~((size < HEIGHT_GATE) & (depth[:, :, None] > 0) & (support > 0))] = 0.0
    return np.array([_unique_support(frame_of, row) for row in support])


def _scored_sightings(stamps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The sightings of whole frames drawn at random, up to about SCORED_SIGHTINGS."""
    frames = rng.permutation(np.unique(stamps))
    per_frame = max(1.0, len(stamps) / len(frames))
    chosen = frames[:max(1, int(SCORED_SIGHTINGS / per_frame))]
    return np.flatnonzero(np.isin(stamps, chosen))


def _unique_support(frame_of: np.ndarray, support: np.ndarray) -> float:
    """Total support (sightings, boxes) when each box of a frame backs one sighting at most:
    each sighting takes its best box, and a box taken twice counts once, at its best."""
    box = np.argmax(support, axis=1)
    value = support[np.arange(len(box)), box]
    key = frame_of * support.shape[1] + box
    order = np.lexsort((-value, key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    return float(value[order][first].sum())


def _local_triples(stamps: np.ndarray, tags: np.ndarray, count: int, rng: np.random.Generator
                   ) -> np.ndarray | None:
    """Up to `count` index triples of sightings of one tag, each the next one's predecessor by
    MIN_SAMPLE_SPREAD_S to MAX_SAMPLE_SPREAD_S."""
    key = tags * TAG_KEY_S + (stamps - stamps.min())  # one sorted axis, tag after tag
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    first = rng.integers(len(key), size=4 * count)
    chain = [first]
    for _ in range(2):
        lo = np.searchsorted(sorted_key, sorted_key[chain[-1]] + MIN_SAMPLE_SPREAD_S)
        hi = np.searchsorted(sorted_key, sorted_key[chain[-1]] + MAX_SAMPLE_SPREAD_S)
        chain.append(np.minimum(lo + (rng.random(len(lo)) * (hi - lo)).astype(int),
                                len(key) - 1))
        chain[-1][hi <= lo] = -1
    triples = np.column_stack(chain)
    triples = triples[(triples >= 0).all(axis=1)][:count]
    return order[triples] if len(triples) else None


def in_view(K: np.ndarray, world_from_optical: np.ndarray, origin: np.ndarray,
            sightings: Sequence[Sighting], person_height: float) -> list[int]:
    """The sightings whose tag a pose puts in front of the camera and near its image (the image
    taken as 2 c_x by 2 c_y, VIEW_MARGIN of it around): the only ones that can say anything."""
    points = np.array([s.ground for s in sightings]) + np.array([0.0, 0.0, person_height / 2])
    pixels, depth = _project(K, world_from_optical[None], origin[None], points)
    size = 2.0 * K[[0, 1], [2, 2]]
    inside = np.all((pixels[0] > -VIEW_MARGIN * size) & (pixels[0] < (1 + VIEW_MARGIN) * size),
                    axis=1)
    return [int(i) for i in np.flatnonzero(inside & (depth[0] > 0))]


POSE, LEVER_ARMS = slice(0, 6), 6  # the parameter vector's parts: pose, then lever arms


def _camera(K: np.ndarray, params: np.ndarray) -> CameraModel:
    """The pinhole camera of the parameters' pose (position, rotation vector)."""
    rotation = Rotation.from_rotvec(params[3:6]).as_matrix()
    return CameraModel(K=K, D=np.zeros(5), position=params[:3].copy(), world_from_optical=rotation)


class BoxModel(NamedTuple):
    """What a box says: a person standing at a ground point, H tall, spans from the projection
    of the head to that of the feet, and its centre is their midpoint, with the detector's
    spread on it. (Its height says how far the person is only as well as people's heights and
    the detector's box heights agree, 1.04 +- 0.14 on real footage, DESIGN.md 7b: the pose is
    fitted to the centres; the heights only screen hypotheses.) The person stands where the tag
    is plus the tag's lever arm (module filter.lever_arm: ahead and left of the walking
    direction, one per tag, a prior of `lever_arm_prior` m on each); standing, `standing_offset`
    away in a direction it keeps through the stand (module docstring)."""

    person_height: float  # m
    sigma_pixels: float
    lever_arm_prior: float  # m
    standing_offset: float = 0.15  # m: sigma of the carrier's offset from a standing tag, per axis


class Problem:
    """The sightings as arrays, and the parameters: the global ones (pose; each tag's lever arm,
    ahead and left) and, per sighting, where the tag truly was less where the radio put it (the
    radio's error, with its covariance as prior)."""

    def __init__(self, K: np.ndarray, sightings: Sequence[Sighting], model: BoxModel):
        self.K, self.sightings, self.model = K, sightings, model
        self.tags = list(dict.fromkeys(s.track for s in sightings))
        self.tag_index = np.array([self.tags.index(s.track) for s in sightings])
        self.tag_ground = np.array([s.ground for s in sightings])
        self.walking_frames = np.array([s.walking_frame for s in sightings])
        self.covariances = np.array([s.covariance for s in sightings])
        self.radio_whiteners = np.linalg.inv(np.linalg.cholesky(self.covariances[:, :2, :2]))
        self.globals = LEVER_ARMS + 2 * len(self.tags)
        by_stamp: dict[float, list[int]] = {}
        for i, s in enumerate(sightings):  # the sightings of one frame share its boxes
            by_stamp.setdefault(s.stamp, []).append(i)
        self.frames = list(by_stamp.values())

    def initial(self, world_from_optical: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """Parameters at a pose, no lever arms, the radio taken as it is."""
        return np.concatenate([origin, Rotation.from_matrix(world_from_optical).as_rotvec(),
                               np.zeros(2 * len(self.tags) + 2 * len(self.sightings))])

    def predict(self, params: np.ndarray, rows: np.ndarray | slice = slice(None),
                radio_error: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Box centres (n, 2) of the sightings' people, their depths (n,) and the Jacobians
        (n, 2, 3) of the centres by the ground point; `radio_error` False: where the radio says."""
        arms = params[LEVER_ARMS:self.globals].reshape(-1, 2)[self.tag_index[rows]]
        offset = np.einsum("nij,nj->ni", self.walking_frames[rows], arms)
        if radio_error:
            offset = offset + params[self.globals:].reshape(-1, 2)[rows]
        ground = self.tag_ground[rows] + np.column_stack([offset, np.zeros(len(offset))])
        camera = _camera(self.K, params)
        head = ground + np.array([0.0, 0.0, self.model.person_height])
        (feet_px, feet_z), (head_px, head_z) = camera.project(ground), camera.project(head)
        J_feet, J_head = camera.projection_jacobian(ground), camera.projection_jacobian(head)
        return 0.5 * (feet_px + head_px), np.minimum(feet_z, head_z), 0.5 * (J_feet + J_head)

    def associate(self, params: np.ndarray, track_gate: float) -> list[int | None]:
        """Per sighting the box that is the tag's, or None: in each frame the assignment of
        boxes to the tags seen then of least total track cost (`track_costs`), a box to one tag
        at most, no pair whose own squared distance (whitened by S = J P J^T + sigma_px^2 I) is
        beyond INLIER_CHI2 or whose track's cost is beyond `track_gate`."""
        predicted, depth, J = self.predict(params, radio_error=False)
        S = J @ self.covariances @ np.swapaxes(J, 1, 2) + self.model.sigma_pixels**2 * np.eye(2)
        whiteners = np.linalg.inv(np.linalg.cholesky(S))
        chi2 = [np.sum(((s.pixels - predicted[i]) @ whiteners[i].T)**2, axis=1) if depth[i] > 0
                else np.full(len(s.pixels), np.inf) for i, s in enumerate(self.sightings)]
        track_cost = self.track_costs(chi2)
        chosen: list[int | None] = [None] * len(self.sightings)
        for rows in self.frames:
            cost = np.array([np.where((chi2[i] < INLIER_CHI2) & (track_cost[i] < track_gate),
                                      track_cost[i], OUTSIDE) for i in rows])
            for r, k in zip(*linear_sum_assignment(cost)):
                if cost[r, k] < OUTSIDE:
                    chosen[rows[r]] = int(k)
        return chosen

    def track_costs(self, chi2: list[np.ndarray]) -> list[np.ndarray]:
        """Per sighting and box (`chi2`: the boxes' whitened squared distances from the tag's
        projection): the mean of that distance, capped at INLIER_CHI2, over every sighting of
        the tag with a box of the same image track, shrunk towards half the cap by
        TRACK_PRIOR_FRAMES. The tag's own person is near all along; a neighbour who passes close
        now and then, or a box merged over the two, is not."""
        sizes = [len(s.image_tracks) for s in self.sightings]
        pairs = np.column_stack([np.repeat(self.tag_index, sizes),
                                 np.concatenate([s.image_tracks for s in self.sightings])])
        _, track_of = np.unique(pairs, axis=0, return_inverse=True)
        capped = np.minimum(np.concatenate(chi2), INLIER_CHI2)
        totals = np.bincount(track_of, capped) + TRACK_PRIOR_FRAMES * INLIER_CHI2 / 2
        counts = np.bincount(track_of) + TRACK_PRIOR_FRAMES
        return np.split((totals / counts)[track_of], np.cumsum(sizes)[:-1])

    def residuals(self, chosen: list[int | None]):
        """The residual function of the chosen boxes (whitened by the box noise), the radio
        errors (whitened by the radio's covariance) and the lever arms (by their prior), and
        its Jacobian's sparsity."""
        rows = np.array([i for i, k in enumerate(chosen) if k is not None], dtype=int)
        observed = np.array([self.sightings[i].pixels[chosen[i]] for i in rows]).reshape(-1, 2)
        G = self.globals

        def residuals(params: np.ndarray) -> np.ndarray:
            boxes = (observed - self.predict(params, rows)[0]) / self.model.sigma_pixels
            radio = np.einsum("nij,nj->ni", self.radio_whiteners, params[G:].reshape(-1, 2))
            return np.concatenate([boxes.ravel(), radio.ravel(),
                                   params[LEVER_ARMS:G] / self.model.lever_arm_prior])

        n, m = len(self.sightings), len(rows)
        box_rows = np.repeat(np.arange(2 * m), LEVER_ARMS + 4)
        arm = LEVER_ARMS + 2 * self.tag_index[rows]
        local = G + 2 * rows
        per_box = np.column_stack([np.tile(np.arange(LEVER_ARMS), (m, 1)), arm, arm + 1,
                                   local, local + 1])
        box_cols = np.repeat(per_box, 2, axis=0).ravel()
        radio_rows = 2 * m + np.repeat(np.arange(2 * n), 2)
        radio_cols = G + np.repeat(np.arange(n) * 2, 4) + np.tile([0, 1, 0, 1], n)
        arm_rows = 2 * m + 2 * n + np.arange(G - LEVER_ARMS)
        sparsity = coo_matrix((np.ones(len(box_rows) + len(radio_rows) + len(arm_rows)),
                               (np.concatenate([box_rows, radio_rows, arm_rows]),
                                np.concatenate([box_cols, radio_cols, LEVER_ARMS + np.arange(
                                    G - LEVER_ARMS)]))),
                              shape=(2 * m + 2 * n + G - LEVER_ARMS, G + 2 * n)).tocsr()
        sparsity.data[:] = 1
        return residuals, sparsity, rows


def track_in_image(K: np.ndarray, sightings: Sequence[Sighting], fit: PoseFit, model: BoxModel
                   ) -> dict[str, np.ndarray]:
    """Each tag's predicted box centres (m, 2) under a fitted pose, from the radio's positions."""
    problem = Problem(K, sightings, model)
    params = problem.initial(Rotation.from_quat(fit.orientation).as_matrix(), fit.position)
    params[LEVER_ARMS:problem.globals] = fit.lever_arms.ravel()
    centres = problem.predict(params, radio_error=False)[0]
    return {tag: centres[problem.tag_index == k] for k, tag in enumerate(problem.tags)}


def refine_pose(K: np.ndarray, sightings: Sequence[Sighting], world_from_optical: np.ndarray,
                origin: np.ndarray, model: BoxModel) -> PoseFit:
    """Least-squares pose from a first one (see the module docstring)."""
    problem = Problem(K, sightings, model)
    params = problem.initial(world_from_optical, origin)
    for refine_pass in range(REFINE_PASSES):
        chosen = problem.associate(params, np.inf if refine_pass < LOOSE_PASSES else TRACK_GATE)
        if sum(k is not None for k in chosen) < MIN_USED:
            break
        residuals, sparsity, _ = problem.residuals(chosen)
        params = least_squares(residuals, params, jac_sparsity=sparsity, bounds=_free(params),
                               loss="soft_l1", f_scale=ROBUST_SCALE, x_scale="jac",
                               max_nfev=PASS_EVALUATIONS).x
    return _fit(problem, params, problem.associate(params, TRACK_GATE))


def _fit(problem: Problem, params: np.ndarray, chosen: list[int | None]) -> PoseFit:
    """PoseFit with the pose's Gauss-Newton covariance (the radio errors marginalised by their
    Schur complement), inflated by the correlation in time of the residuals."""
    used = [i for i, k in enumerate(chosen) if k is not None]
    covariance, rmse = np.full((6, 6), np.inf), float("nan")
    if len(used) >= MIN_USED:
        residuals, sparsity, rows = problem.residuals(chosen)
        fit = least_squares(residuals, params, jac_sparsity=sparsity, bounds=_free(params),
                            max_nfev=1)  # its Jacobian
        white = residuals(params)
        boxes = white[:2 * len(rows)].reshape(-1, 2)
        radio = white[2 * len(rows):2 * len(rows) + 2 * len(problem.sightings)].reshape(-1, 2)
        rmse = problem.model.sigma_pixels * float(np.sqrt(np.mean(np.sum(boxes**2, axis=1))))
        tracks = [problem.sightings[i].track for i in rows]
        scale = max(correlation_inflation(boxes, tracks),
                    correlation_inflation(radio[rows], tracks))
        schur = _schur(fit.jac, problem.globals)
        if schur is not None:
            covariance = schur.covariance[POSE, POSE] * scale + stand_covariance(
                fit.jac, schur, problem.globals, 2 * len(rows),
                stands(problem.sightings, rows), problem.model.standing_offset)
    return PoseFit(params[:3].copy(), Rotation.from_rotvec(params[3:6]).as_quat(), covariance,
                   len(used), rmse, chosen,
                   params[LEVER_ARMS:problem.globals].reshape(-1, 2).copy())


def _free(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """No bounds, as arrays: given as scalars, scipy's finite differences expand them to the
    parameters' size with np.resize at every Jacobian (16 % of a tram_stop calibration)."""
    return np.full(len(params), -np.inf), np.full(len(params), np.inf)


class Schur(NamedTuple):
    """The normal equations J^T J of a fit, the per-sighting 2x2 blocks eliminated: the
    globals' covariance, the globals-by-locals block and the locals' inverted blocks."""

    covariance: np.ndarray  # (g, g)
    across: np.ndarray  # (g, n, 2)
    local_inverse: np.ndarray  # (n, 2, 2)


def _schur(jacobian, globals_: int) -> Schur | None:
    """The normal equations for the first `globals_` parameters, the rest (2x2 blocks that
    only interact with themselves and the globals) eliminated by the Schur complement; None
    when singular."""
    H = csr_matrix(jacobian.T @ jacobian)
    Hgg = H[:globals_, :globals_].toarray()
    Hgl = H[:globals_, globals_:].toarray()
    n = (H.shape[0] - globals_) // 2
    diagonal, beside = H.diagonal()[globals_:], H.diagonal(1)[globals_:]
    local = np.zeros((n, 2, 2))
    local[:, 0, 0], local[:, 1, 1] = diagonal[0::2], diagonal[1::2]
    local[:, 0, 1] = local[:, 1, 0] = beside[0::2]
    blocks, inverse = Hgl.reshape(globals_, n, 2), np.linalg.inv(local)
    reduced = Hgg - np.einsum("gni,nij,hnj->gh", blocks, inverse, blocks,
                              optimize=True)  # pairwise, as a matrix product: 20x faster
    if np.linalg.cond(reduced) > 1e12:
        return None
    return Schur(np.linalg.inv(reduced), blocks, inverse)


def stands(sightings: Sequence[Sighting], rows: np.ndarray) -> list[np.ndarray]:
    """The stands among the sightings whose boxes were used (`rows`): per tag, runs of
    sightings while standing (no walking frame), ended by walking or STAND_GAP_S without a
    sighting; each as the indices of its sightings."""
    runs: list[list[int]] = []
    last: dict[str, tuple[float, int]] = {}  # per tag: its last used sighting's stamp, run
    for i in sorted(rows, key=lambda i: (sightings[i].track, sightings[i].stamp)):
        s = sightings[i]
        stamp, run = last.get(s.track, (-np.inf, -1))
        if s.walking_frame.any():
            run = -1
        elif run < 0 or s.stamp - stamp > STAND_GAP_S:
            run = len(runs)
            runs.append([i])
        else:
            runs[run].append(i)
        last[s.track] = (s.stamp, run)
    return [np.array(run) for run in runs]


def stand_covariance(jacobian, schur: Schur, globals_: int, box_rows: int,
                     runs: Sequence[np.ndarray], sigma: float) -> np.ndarray:
    """The pose covariance (6 x 6) that offsets of sigma `sigma` (m, per axis), one through each
    stand (`runs`: sighting indices), give the fit (Schmidt's consider covariance). An offset
    moves the stand's box residuals (the first `box_rows` rows) as its sightings' radio errors
    (columns globals_ + 2 i, + 1) would; the fit's linear response, -(J^T J)^-1 J^T dr, moves
    the pose."""
    if not runs:
        return np.zeros((6, 6))
    n = schur.local_inverse.shape[0]
    sightings = np.concatenate(runs)
    stand = np.repeat(np.arange(len(runs)), [len(run) for run in runs])
    offsets = coo_matrix((np.ones(2 * len(sightings)),  # radio error column -> stand offset
                          (np.concatenate([2 * sightings, 2 * sightings + 1]),
                           np.concatenate([2 * stand, 2 * stand + 1]))),
                         shape=(2 * n, 2 * len(runs))).tocsr()
    J = csr_matrix(jacobian)
    shift = (J[:box_rows, globals_:] @ offsets).toarray()
    b = np.asarray(J[:box_rows].T @ shift)
    b_global, b_local = b[:globals_], b[globals_:].reshape(n, 2, -1)
    response = schur.covariance[POSE] @ (b_global - np.einsum(
        "gni,nij,njk->gk", schur.across, schur.local_inverse, b_local, optimize=True))
    return sigma**2 * response @ response.T


def correlation_inflation(white: np.ndarray, tracks: Sequence[str], max_lag: int = 50) -> float:
    """Integrated autocorrelation time of the whitened residuals (n, 2), along each track in
    order: how many correlated residuals count as one independent one (>= 1). Sokal's window:
    the sum stops at the first lag whose correlation is no longer positive."""
    names = np.asarray(tracks)
    worst = 1.0
    for component in range(white.shape[1]):
        series = [white[names == name, component] for name in dict.fromkeys(tracks)]
        centred = [x - x.mean() for x in series if len(x) > 2]
        total = sum(float(x @ x) for x in centred)
        if not total:
            continue
        tau = 1.0
        for lag in range(1, max_lag):
            rho = sum(float(x[:-lag] @ x[lag:]) for x in centred if len(x) > lag) / total
            if rho <= 0.0:
                break
            tau += 2.0 * rho
        worst = max(worst, tau)
    return worst
