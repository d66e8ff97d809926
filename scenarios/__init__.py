"""The explicit scenario registry: one module per numerical example of the text (and per example beyond it).

Each module defines ``run(fast: bool, seed: int, out: pathlib.Path) -> dict`` and a one-line
``SUMMARY``. The CLI writes the returned dict as ``results.json``.
"""

from __future__ import annotations

import importlib

from casadi_rmpc.errors import UnknownScenarioError

__all__ = ["REGISTRY", "ids", "load", "record", "describe", "unknown_message"]

#: scenario id -> module (ids name the text's section or example)
REGISTRY: dict[str, str] = {
    "flagship_ch3_mujoco": "casadi_rmpc.scenarios.flagship_ch3_mujoco",
    "sets_p2_25": "casadi_rmpc.scenarios.sets_p2_25",
    "ex2_1_shrinking_vs_rigid": "casadi_rmpc.scenarios.ex2_1_shrinking_vs_rigid",
    "ex2_2_duality_reformulation": "casadi_rmpc.scenarios.ex2_2_duality_reformulation",
    "ex2_3_disturbance_feedback_roa": "casadi_rmpc.scenarios.ex2_3_disturbance_feedback_roa",
    "ex2_4_polytopic_tube_vs_ellipsoidal": "casadi_rmpc.scenarios.ex2_4_polytopic_tube_vs_ellipsoidal",
    "s3_4_1_simple_rmpc_vs_tube15": "casadi_rmpc.scenarios.s3_4_1_simple_rmpc_vs_tube15",
    "s3_4_2_simple_rmpc_vs_tube19": "casadi_rmpc.scenarios.s3_4_2_simple_rmpc_vs_tube19",
    "s3_4_3_rollout_vs_clqr84": "casadi_rmpc.scenarios.s3_4_3_rollout_vs_clqr84",
    "s4_5_1_alg1_vs_tube15": "casadi_rmpc.scenarios.s4_5_1_alg1_vs_tube15",
    "s4_5_2_alg1_vs_tube19": "casadi_rmpc.scenarios.s4_5_2_alg1_vs_tube19",
    "s4_5_3_alg1_vs_ch3": "casadi_rmpc.scenarios.s4_5_3_alg1_vs_ch3",
    "s5_5_1_lipschitz_exploration": "casadi_rmpc.scenarios.s5_5_1_lipschitz_exploration",
    "s5_5_2_lipschitz_robust_control": "casadi_rmpc.scenarios.s5_5_2_lipschitz_robust_control",
    "s6_6_offset_adaptation": "casadi_rmpc.scenarios.s6_6_offset_adaptation",
    "s6_7_1_lpv_roa_enlargement": "casadi_rmpc.scenarios.s6_7_1_lpv_roa_enlargement",
    "s6_7_2_lpv_computation_times": "casadi_rmpc.scenarios.s6_7_2_lpv_computation_times",
    "s7_4_1_support_scaling_counterexample": "casadi_rmpc.scenarios.s7_4_1_support_scaling_counterexample",
    "s7_5_1_lrbf_dsf_probability": "casadi_rmpc.scenarios.s7_5_1_lrbf_dsf_probability",
    "s7_5_2_lrbf_performance_loss": "casadi_rmpc.scenarios.s7_5_2_lrbf_performance_loss",
    "s8_5_1_icl_failure_probability": "casadi_rmpc.scenarios.s8_5_1_icl_failure_probability",
    "s8_5_2_icl_safety_performance": "casadi_rmpc.scenarios.s8_5_2_icl_safety_performance",
    "s9_2_swingup_rollouts": "casadi_rmpc.scenarios.s9_2_swingup_rollouts",
    "s9_3_3_camera_noise_histogram": "casadi_rmpc.scenarios.s9_3_3_camera_noise_histogram",
    "s9_4_2_mujoco_catches": "casadi_rmpc.scenarios.s9_4_2_mujoco_catches",
    "s10_4_2_strategy_trajectories": "casadi_rmpc.scenarios.s10_4_2_strategy_trajectories",
    "s10_4_3_strategy_100_trials": "casadi_rmpc.scenarios.s10_4_3_strategy_100_trials",
    # beyond the text: the NMPC path (OCP -> real-time iteration in C -> MuJoCo) and its peer
    "nmpc_cartpole_swingup": "casadi_rmpc.scenarios.nmpc_cartpole_swingup",
    "nmpc_segway_vs_ampyc": "casadi_rmpc.scenarios.nmpc_segway_vs_ampyc",
    "nmpc_multistage_vs_dompc": "casadi_rmpc.scenarios.nmpc_multistage_vs_dompc",
    "mhe_cartpole": "casadi_rmpc.scenarios.mhe_cartpole",
    "mhe_ch9_camera": "casadi_rmpc.scenarios.mhe_ch9_camera",
    # beyond the text: the method families of the best peer (ampyc), each with its guarantee tested
    "safety_filter": "casadi_rmpc.scenarios.safety_filter",
    "smpc_prs": "casadi_rmpc.scenarios.smpc_prs",
    "ellipsoidal_tube_sdp": "casadi_rmpc.scenarios.ellipsoidal_tube_sdp",
    "nonlinear_tube_mpc": "casadi_rmpc.scenarios.nonlinear_tube_mpc",
    # beyond the text: a user's plant (4-20 states), the size ladder and a 12-state quadrotor
    "scale_chain_of_masses": "casadi_rmpc.scenarios.scale_chain_of_masses",
    "quadrotor_hover_robust": "casadi_rmpc.scenarios.quadrotor_hover_robust",
}


def ids() -> list[str]:
    """The registered scenario ids, in registry order."""
    return list(REGISTRY)


def describe(scenario_id: str) -> tuple[str, str]:
    """(title, what it supports) of a registered scenario, for ``casadi-rmpc list``."""
    rec = record(scenario_id)
    return rec.summary, "supports: " + (", ".join(rec.supports) or "run")


def unknown_message(scenario_id: str) -> str:
    """What to say about an id that is not registered."""
    return f"unknown scenario {scenario_id!r}; known: {', '.join(REGISTRY)}"


def load(scenario_id: str):
    """The module of a registered scenario; UnknownScenarioError for any other id."""
    if scenario_id not in REGISTRY:
        raise UnknownScenarioError(unknown_message(scenario_id))
    return importlib.import_module(REGISTRY[scenario_id])


def record(scenario_id: str):
    """The ``ScenarioRecord`` of a registered scenario (what its module declares, read once)."""
    from casadi_rmpc.experiments.runner import ScenarioRecord

    return ScenarioRecord.of(scenario_id, load(scenario_id))
