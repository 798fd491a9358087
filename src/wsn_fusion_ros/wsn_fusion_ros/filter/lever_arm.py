"""The tag's offset from the body the camera sees: a lever arm in the walking direction's frame.

A box gives the body centre; the tag is carried beside it (in a hand, a pocket) a tenth of a
metre or more off, on the same side of the walker as they walk. The offset l = (ahead, left) of
the body centre from the tag is two random-walk states of the fused filter, after its range error
states (error_states.ErrorStates appends them; the ranges never see them): body = tag + W(v) l,
where W's columns are the unit walking direction v / |v| and its left normal (the pixel
measurement's Jacobian gets J W in those columns). Standing still, or with the walking direction
poorly known, W = 0: the offset is left out and counted as spread (camera.sigma_tag_offset).
"""
import numpy as np
from numba import njit

WALK = 1e-5  # m^2/s: random walk of the offset (a tag changing hands, a bag set down)
WALKING_SPEED = 0.5  # m/s: slower than this the velocity's direction is no walking direction
HEADING_SIGMA = 0.7  # rad: a walking direction known no better than this is not used


@njit(cache=True)
def walking_frame_into(state, covariance, W):  # pragma: no cover  (compiled by numba)
    """W (2 x 2: columns ahead and left) of a state (x, vx, y, vy, ...) given its covariance,
    written into `W`: zero where the speed is below WALKING_SPEED or its direction uncertain
    by more than HEADING_SIGMA (the velocity's sigma across it, over the speed)."""
    vx, vy = state[1], state[3]
    speed = np.sqrt(vx * vx + vy * vy)
    scale = speed if speed > 0.0 else 1.0
    ahead_x, ahead_y = vx / scale, vy / scale
    left_x, left_y = -ahead_y, ahead_x
    across = (left_x * (covariance[1, 1] * left_x + covariance[1, 3] * left_y)
              + left_y * (covariance[3, 1] * left_x + covariance[3, 3] * left_y))
    if speed < WALKING_SPEED or np.sqrt(across) > HEADING_SIGMA * speed:
        W[:, :] = 0.0
    else:
        W[0, 0], W[1, 0], W[0, 1], W[1, 1] = ahead_x, ahead_y, left_x, left_y


@njit(cache=True)
def walking_frames(states: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """W (n x 2 x 2) of each of a stack of states and covariances (`walking_frame_into`)."""
    frames = np.empty((states.shape[0], 2, 2))
    for k in range(states.shape[0]):
        walking_frame_into(states[k], covariances[k], frames[k])
    return frames
