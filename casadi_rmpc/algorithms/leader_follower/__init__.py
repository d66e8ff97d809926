"""Algorithm 7 — collaborative obstacle avoidance with environment learning (Ch. 10).

Two point robots carry a rod through obstacles they only see with short-range lidars, without
communicating. Per sampling period T_s (Algorithm 7, with Table 10.1's δ):

1. the leader senses, then solves its MPC (10.19) (``trajopt.leader``, declared once;
   its point cloud is a parameter buffer) and applies u_t (10.11) over the whole period;
2. on [t, t + δ) the follower keeps its previous input; at t + δ it infers û_t from its own
   measurements (Appendix: the Euler step over δ is linear in u), senses, finds its critical
   obstacle point (10.6) and applies (10.13) on [t + δ, t + T_s);
3. at t + T_s the leader infers v̂ from the step over [t + δ, t + T_s) (the footnote's μ = T_s - δ:
   with Table 10.1's δ = 0.02 s > T_s / 2, t + 2δ lies past the period), and where v̂ departs from
   K_2 u it recovers φ̂, d̂ (10.20) and the critical point (10.15), added to its obstacles (10.16);
4. both evaluate the switch (10.18) with their own estimates; a switch exchanges the roles, the
   obstacle memories, and which robot the cost tracks.

Strategies (§10.4): ``no_learning`` (the leader uses only what it sees), ``no_switching``
(learning, fixed roles), ``algorithm7``.

Choices the text leaves open (``CHOICES``): d_cr = 1.1 m (the prose and the author's code; Table
10.1's 1.4 m exceeds the 1.2 m lidar range, so points between could never be seen); the reaction
of (10.8) pushes the follower *away* from the critical point (as printed, [cos φ, -sin φ] in the
rod frame points at it; the author's code adds π to φ); the obstacle layout of the author's code.
"""

from ...plants.rod_world import Layout, RodModelPlant, lidar_scan, random_layout, rod_hits
from .campaign import LeaderFollowerTrial
from .episode import LeaderController, RodPeriodPlant, TransportTask, TrialResult, run_trial
from .figures import LABELS, draw_trial
from .robots import CHOICES, S0, S_TAR, STRATEGIES, Config, ObstacleMemory, follower_reaction, infer_critical_point

__all__ = ["Layout", "RodModelPlant", "lidar_scan", "random_layout", "rod_hits",
           "LeaderFollowerTrial", "LeaderController", "RodPeriodPlant", "TransportTask",
           "TrialResult", "run_trial", "LABELS", "draw_trial", "CHOICES", "S0", "S_TAR",
           "STRATEGIES", "Config", "ObstacleMemory", "follower_reaction", "infer_critical_point"]
