"""The tag's offset from the body the camera sees: a lever arm in the walking direction's frame.

A box gives the body centre; the tag is carried beside it (in a hand, a pocket) a tenth of a
metre or more off, on the same side of the walker as they walk. The offset l = (ahead, left) of
the body centre from the tag is two random-walk states of the fused filter, after its range error
states (error_states.ErrorStates appends them; the ranges never see them): body = tag + W(v) l,
where W's columns are the unit walking direction v / |v| and its left normal (the pixel
measurement's Jacobian gets J W in those columns). Standing still, or with the walking direction
poorly known, W = 0: the offset is left out and counted as spread (camera.sigma_tag_offset).
"""
from typing import NamedTuple

import numpy as np


WALK = 1e-5  # m^2/s: random walk of the offset (a tag changing hands, a bag set down)
WALKING_SPEED = 0.5  # m/s: slower than this the velocity's direction is no walking direction
HEADING_SIGMA = 0.7  # rad: a walking direction known no better than this is not used


class LeverArm(NamedTuple):
    """The lever-arm states of a stack of filter states (rows): their first column, and each
    state's W (n x 2 x 2), zero where it is not walking."""

    column: int
    frames: np.ndarray

    @classmethod
    def of(cls, column: int, states: np.ndarray, covariances: np.ndarray) -> "LeverArm":
        """W of each state (rows: x, vx, y, vy, ...) given its covariance: columns ahead and left,
        zero where the speed is below WALKING_SPEED or its direction uncertain by more than
        HEADING_SIGMA."""
        velocity = states[:, [1, 3]]
        speed = np.linalg.norm(velocity, axis=1)
        ahead = velocity / np.where(speed > 0.0, speed, 1.0)[:, None]
        left = np.column_stack([-ahead[:, 1], ahead[:, 0]])
        frames = np.stack([ahead, left], axis=2)
        across = np.einsum("ki,kij,kj->k", left, covariances[:, [1, 3]][:, :, [1, 3]], left)
        frames[(speed < WALKING_SPEED) | (np.sqrt(across) > HEADING_SIGMA * speed)] = 0.0
        return cls(column, frames)
