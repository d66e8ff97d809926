"""The cup-and-ball catch of Ch. 9 (§9.3-§9.4): output-feedback tube MPC with a learned
camera-noise support V̂(n), closing a 100 Hz loop against the MuJoCo cup-and-ball.

One roll-out is one MuJoCo episode in up to two phases, each a ``run_loop``:

1. swing-up (optional, ``SwingUpPlan``): the IPOPT plan of (9.3) with its TVLQR feedback, forces
   on the cup, until i = N, where the string goes slack (§9.2);
2. catch and after: the relative model (9.4), e = cup - ball, u = the relative velocity, driven
   through ``RelativeVelocityPlant`` (the cup's velocity command is u plus the ball's predicted
   velocity, Assumption 9.3, tracked by the cup's velocity servo). The camera (9.15) at 60 FPS
   gives y = e + v through ``CatchTask``; the ``prediction``-form Luenberger observer of §9.3.2
   starts from the a-priori estimate (9.14); for t < T the compiled (9.12) gives (9.13)
   (``OutputFeedbackTubeController``); after T the post-catch policy of the variant runs until
   the roll-out ends.

Variants (the text's task ends at T and says nothing of what follows; it also does not say which
point of the cup e refers to):

- ``"text"``: e refers to the cup's target site (where the swing-up of E22 aims the ball and the
  author's criterion is measured), so ē_T = 0 brings the ball onto the lips within T; after T
  the cup stops and holds still (as the author's simulation does);
- ``"soft"`` (ours, a named improvement): e refers to where a caught ball's centre rests on the
  lips, so the nominal approach ends at zero relative velocity on contact; after T the cup keeps
  following the ball in free fall, closes what gap is left, then decelerates at
  ``DECELERATION`` per axis (below what the lips hold laterally);
- ``"author"``: e refers to the cup body's origin, as the author's code's ``ball_to_cup`` (the
  nominal approach ends with the ball's centre 2.8 cm above where it rests); after T the cup
  stops, as in ``"text"``.

Design choices (``design_catch(..., choices=)``): ``"ours"``, the text's (9.12)-(9.14), or
``"author"``, the author's public code's (``author_code``: the nominal propagated from
ê_0 - 0.6 v(R^con), ê_0 from the first measurement, its cost with k² R on late inputs).

Success (§9.3.4, "the ball successfully ending up inside the cup at the end of a roll-out"),
made precise on the MJCF: at the end of the roll-out (1 s after the catch's start) the ball
rests on the lips, within 1 cm per axis of its resting position, with relative speed <= 0.1 m/s.
The author's simulation criterion is recorded beside it: the ball never falls more than 0.3 m
below the cup's target site within that 1 s.
"""

from .author_code import (
                    AuthorStart,
                    NearestEstimateObserver,
                    PropagatedNominalController,
                    author_catch_mpc,
                    author_start,
)
from .campaign import CatchCampaign, CatchCase
from .catch import (
                    APPROACH_TIME,
                    DECELERATION,
                    DT,
                    K_GAIN,
                    L_GAIN,
                    ROLLOUT_S,
                    U_MAX,
                    BallPredictor,
                    CatchController,
                    CatchDesign,
                    CatchTask,
                    Q,
                    R,
                    RelativeVelocityPlant,
                    RolloutOutcome,
                    T,
                    author_initial_state,
                    catch_declaration,
                    catch_rollout,
                    design_catch,
                    state_set,
                    system,
)
from .geometry import (
                    AUTHOR_DROP,
                    AUTHOR_E_TR,
                    CUP_POINTS,
                    GRAVITY,
                    SUCCESS_SPEED,
                    SUCCESS_TOL,
                    TARGET_BELOW_CUP,
                    VARIANTS,
                    author_e_tr,
                    box_bounds,
                    relative_position,
                    rest_offset,
)
from .swingup import BallTrace, SwingUpPlan, swingup_perturbation, swingup_rollout

__all__ = ["AuthorStart", "NearestEstimateObserver", "PropagatedNominalController", "author_catch_mpc", "author_start",
           "CatchCampaign", "CatchCase", "APPROACH_TIME", "DECELERATION", "DT", "K_GAIN", "L_GAIN",
           "ROLLOUT_S", "U_MAX", "BallPredictor", "CatchController", "CatchDesign", "CatchTask",
           "Q", "R", "RelativeVelocityPlant", "RolloutOutcome", "T", "author_initial_state",
           "catch_declaration", "catch_rollout", "design_catch", "state_set", "system",
           "AUTHOR_DROP", "AUTHOR_E_TR", "CUP_POINTS", "GRAVITY", "SUCCESS_SPEED", "SUCCESS_TOL",
           "TARGET_BELOW_CUP", "VARIANTS", "author_e_tr", "box_bounds", "relative_position",
           "rest_offset", "BallTrace", "SwingUpPlan", "swingup_perturbation", "swingup_rollout"]
