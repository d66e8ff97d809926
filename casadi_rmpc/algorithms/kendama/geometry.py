"""The cup-and-ball geometry of Ch. 9 the catch refers to: the cup's reference points per variant
(the target site of the MJCF, or where a caught ball rests), e = cup - ball in those coordinates,
the author's initial-error box and the success tolerances."""

from __future__ import annotations

import numpy as np

from ...errors import InvalidArgumentError
from ...sets import Box, Polytope

__all__ = ["GRAVITY", "AUTHOR_E_TR", "SUCCESS_TOL", "SUCCESS_SPEED", "AUTHOR_DROP",
           "TARGET_BELOW_CUP", "CUP_POINTS", "VARIANTS", "relative_position", "rest_offset",
           "author_e_tr", "box_bounds"]


GRAVITY = 9.81
#: the author's initial-error box; the text's E_tr (§9.4.1) prints it as [-0.316, 0.349] x
#: [-0.2095, 0.2457], which reads as these magnitudes with garbled signs
AUTHOR_E_TR = Box([-0.3492, -0.2457], [-0.3158, -0.2095])
SUCCESS_TOL, SUCCESS_SPEED = 0.01, 0.1  # m, m/s
AUTHOR_DROP = 0.3  # m below the target site (the author's criterion)
TARGET_BELOW_CUP = 0.05  # the target site in the cup frame
#: the cup's reference point of e per variant, in the cup frame (x, z): the target site, where
#: a caught ball's centre rests (the MJCF's REST_OFFSET below the cup body), or the cup body's
#: origin (the author's code: ``Physics.ball_to_cup`` is the cup body's position minus the ball's)
CUP_POINTS = {"text": (0.0, -TARGET_BELOW_CUP), "soft": (0.0, -0.0277), "author": (0.0, 0.0)}
VARIANTS = tuple(CUP_POINTS)
#: e of the author's initial-error box is measured from the cup body's origin (its ball and cup
#: bodies share one home position, so the ball's initial joint offsets are -e)
_AUTHOR_POINT = CUP_POINTS["author"]


def _point(variant: str) -> np.ndarray:
    if variant not in CUP_POINTS:
        raise InvalidArgumentError(f"variant {variant!r} unknown; valid: {', '.join(CUP_POINTS)}")
    return np.asarray(CUP_POINTS[variant], float)


def relative_position(cup_ball, variant: str = "text") -> np.ndarray:
    """e of (9.4): the variant's cup point minus the ball centre."""
    return cup_ball.relative_position() + _point(variant)


def rest_offset(variant: str = "text") -> np.ndarray:
    """e with the ball at rest on the lips."""
    from ...plants.cup_ball import REST_OFFSET

    return REST_OFFSET + _point(variant)


def author_e_tr(variant: str = "text") -> Polytope:
    """The author's initial-error box in the variant's coordinates."""
    return AUTHOR_E_TR.translate(_point(variant) - np.asarray(_AUTHOR_POINT))


def box_bounds(P: Polytope) -> tuple:
    """(lower, upper) of P's bounding box as tuples of floats (hashable, picklable: campaign cases)."""
    return tuple(tuple(float(v) for v in side) for side in P.bounds())
