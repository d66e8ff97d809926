"""Every registered scenario runs in fast mode through the CLI and writes its contract."""

import json

import pytest

import casadi_rmpc.scenarios as scenarios
from casadi_rmpc.cli import main

REQUIRED_KEYS = {
    "flagship_ch3_mujoco": ["roa", "identification", "mujoco_loop", "latency_us_per_horizon"],
    "sets_p2_25": ["mrpi", "max_rpi", "tightened_state_sets", "volumes"],
    "ex2_1_shrinking_vs_rigid": ["roa_area", "roa_contains", "feasible_points", "mc"],
    "ex2_2_duality_reformulation": ["feasible_interval", "M_at_x0_0.5"],
    "ex2_3_disturbance_feedback_roa": ["roa_area", "roa_contains", "feasible_points", "mc"],
    "s7_4_1_support_scaling_counterexample": ["minimal_scaling"],
    "s7_5_1_lrbf_dsf_probability": ["cases", "claims"],
    "s7_5_2_lrbf_performance_loss": ["cases", "claims"],
    "ex2_4_polytopic_tube_vs_ellipsoidal": ["roa_volume", "ratio_tube19_vs_lmi71_at_5_4", "online_time_s", "ratio_range"],
    "s3_4_1_simple_rmpc_vs_tube15": ["roa_volume", "roa_ratio_vs_tube15", "roa_containment_vs_tube15",
                                     "online_time_s", "offline_time_s", "mc"],
    "s3_4_2_simple_rmpc_vs_tube19": ["roa_volume", "roa_ratio_vs_tube19", "online_time_s", "offline_time_s"],
    "s3_4_3_rollout_vs_clqr84": ["roa_volume", "rollout_closed_loop"],
    "s4_5_1_alg1_vs_tube15": ["roa_volume", "roa_ratio_vs_tube15", "online_time_s", "offline_time_s", "mc"],
    "s4_5_2_alg1_vs_tube19": ["roa_volume", "roa_ratio_vs_tube19", "online_time_s", "offline_time_s"],
    "s4_5_3_alg1_vs_ch3": ["roa_volume", "roa_ratio_alg1_vs_ch3", "mc"],
    "s6_6_offset_adaptation": ["mc", "theta_contains_truth", "rebuilds", "facets_per_step", "online_time_s",
                               "choices", "figures"],
    "s6_7_1_lpv_roa_enlargement": ["theta_contains_truth", "roa_area_initial", "roa_area_final", "mc", "choices"],
    "s6_7_2_lpv_computation_times": ["online_time_s", "text_table_6_1_s", "speedup_vs_table_6_1", "choices"],
    "s5_5_1_lipschitz_exploration": ["j_terminal_nonempty", "truth_inside_all", "intersections_shrink",
                                     "terminal_set_area", "choices", "figures"],
    "s5_5_2_lipschitz_robust_control": ["terminal_set_area", "mc", "per_step_ms", "choices", "figures"],
    "s8_5_1_icl_failure_probability": ["cases", "rebuilds", "choices", "figures"],
    "s9_3_3_camera_noise_histogram": ["cases", "noise_model", "stale_frame_share_at_100Hz", "choices", "figures"],
    "s8_5_2_icl_safety_performance": ["cases", "rebuilds", "choices", "figures"],
    "s10_4_2_strategy_trajectories": ["layout", "strategies", "claims", "choices", "figures"],
    "s10_4_3_strategy_100_trials": ["strategies", "plant", "leader_solve_ms", "follower_inference_error",
                                    "choices", "figures"],
    "s9_4_2_mujoco_catches": ["cases", "end_to_end", "variants", "qp_latency_us", "qp_harness_us", "campaign_time_s",
                              "choices", "figures"],
}
ICL = {"s8_5_1_icl_failure_probability", "s8_5_2_icl_safety_performance"}
CH6 = {"s5_5_1_lipschitz_exploration", "s5_5_2_lipschitz_robust_control", "s6_6_offset_adaptation", "s6_7_1_lpv_roa_enlargement", "s6_7_2_lpv_computation_times"}
LPV_MC = {"s3_4_1_simple_rmpc_vs_tube15", "s4_5_3_alg1_vs_ch3", "s4_5_1_alg1_vs_tube15"}


def check_lpv_mc(mc):
    """F1 in the LPV scenarios: no violation under vertex switching and at the true model."""
    blocks = [mc] if "vertex_switching" in mc else list(mc.values())
    for b in blocks:
        for label in ("vertex_switching", "true_model"):
            assert b[label]["runs"] > 0
            assert b[label]["state_violations"] == 0 and b[label]["input_violations"] == 0, (label, b[label])
            assert b[label]["infeasible_steps"] == 0, (label, b[label])  # started inside its own ROA


def check_lti_roa_claims(r):
    """The text's claims in E01/E03: nested ROAs and zero violations in closed loop (F1)."""
    assert all(r["roa_contains"].values()), r["roa_contains"]
    mc = r["mc"]
    assert mc["runs"] > 0 and mc["steps"] > 0
    assert mc["state_violations"] == 0 and mc["input_violations"] == 0 and mc["infeasible_steps"] == 0


# ---- results contracts beyond the declared CLAIMS: structure the issues promise, and what keeps a
# ---- guarantee from holding vacuously (a claim over zero runs)

def _rollout_ran(r):
    assert r["rollout_closed_loop"]["runs"] > 0


def _lpv_mc(r):
    check_lpv_mc(r["mc"])


def _all_claims_hold_even_fast(r):  # Ch. 5-6: the reproductions hold in fast mode too
    assert all(r["claims"].values()), r["claims"]


def _duality_interval(r):
    assert r["feasible_interval"] == [-1.0, 1.0]


def _icl_cases(r):  # one case per ε with the keys; Prop. 8.2 for the hull
    assert [c["epsilon"] for c in r["cases"]] == [0.0, 0.3, 0.5]
    for c in r["cases"]:
        assert {"epsilon", "j_bar", "eps_hat", "eps_hat_ci95", "cost_ratio", "certificate"} <= set(c)
    assert r["cases"][0]["eps_hat"] == 0.0 and r["cases"][0]["set_inside_true_constraints"]


def _catch_cases(r):  # one case per n, support and variant with the keys; nothing lost
    assert not r["rollout_errors"]
    assert r["qp_harness_us"]["self_check_passed"] and r["qp"]["builds"] == 1
    assert {c["support"] for c in r["cases"]} == {"ch7", "author"}
    assert {c["choices"] for c in r["cases"]} == {"ours", "author"}
    assert len(r["cases"]) == sum(len(cs) for cs in r["variants"].values())
    for cases in r["variants"].values():
        assert [c["n"] for c in cases] == r["n_grid"]
        for c in cases:
            assert {"n", "support", "choices", "variant", "start", "rollouts", "catches", "catch_rate", "ci95",
                    "author_criterion_rate", "trial_failures", "paired", "V_hat", "U_bar",
                    "velocity_z_at_T"} <= set(c) and c["rollouts"] == c["requested"]
            assert c["ci95"][0] <= c["catch_rate"] <= c["ci95"][1]
            assert c["infeasible_steps"] == 0 and c["design_feasible"]  # V̂(n) ⊇ V: (9.12) never lost
            pair = c["paired"]
            assert pair["pairs"] == c["rollouts"] and 0 <= pair["p_value"] <= 1
            # the pairs account for the rate difference to the smallest n exactly
            assert pair["gained"] - pair["lost"] == c["catches"] - cases[0]["catches"]
        assert cases[0]["paired"] == {"pairs": cases[0]["rollouts"], "gained": 0, "lost": 0, "p_value": 1.0}


def _strategy_outcomes(r):  # Figs. 10.3-10.5: collide, collide, succeed
    assert r["claims"]["outcomes_as_in_text"], r["strategies"]


def _strategy_table(r):  # Table 10.2's keys per strategy, nothing lost
    assert not r["trial_errors"] and r["follower_inference_error"] < 1e-9
    for row in r["strategies"].values():
        assert {"trials", "success", "collision", "timeout", "avg_steps_cft", "ci95"} <= set(row)
        assert row["trials"] == r["layouts"] and row["other"] == 0


def _noise_cases(r):
    assert r["cases"]


def _lrbf_cases(r):  # one entry per (family, α), per-iteration lists, no lost runs
    assert not r["failures"]
    assert {(c["family"], c["alpha"]) for c in r["cases"]} == {
        (f, a) for f in ("uniform", "truncated_normal") for a in (0.05, 0.70)}
    for c in r["cases"]:
        for key in ("p_dsf_lrbf", "p_dsf_hull", "cost_ratio", "scf_events"):
            assert len(c[key]) == r["J"]


#: the size ladder's formulations: the QPs of Ch. 2 and (2.29) by the structured solver
LADDER = ("nominal", "shrinking_tube", "rigid_tube", "disturbance_feedback", "disturbance_feedback_riccati")


def _ladder_cases(r):  # issue 37's results contract: one case per (formulation, n_x, N), nothing lost
    keys = {"formulation", "nx", "N", "outcome", "offline_s", "n_var", "n_g", "solve_us", "backend"}
    assert r["cases"] and all(keys <= set(c) for c in r["cases"])
    assert {(c["formulation"], c["nx"], c["N"]) for c in r["cases"]} == {
        (f, nx, 10) for f in LADDER for nx in (2, 4, 8)}
    for c in r["cases"]:
        assert c["outcome"] in ("ok", "refused")
        if c["outcome"] == "ok":
            assert c["solve_us"]["median"] <= c["solve_us"]["p99"] and c["n_var"] > 0 and c["backend"]
    assert set(r["exponents"]) == set(LADDER)
    assert all({"offline", "online"} <= set(e) for e in r["exponents"].values())


def _quadrotor_closed_loops(r):
    for f in ("nominal", "shrinking_tube", "rigid_tube", "disturbance_feedback", "disturbance_feedback_riccati",
              "safety_filter"):
        c = r["closed_loop"][f]
        assert c["outcome"] == "ok" and c["steps"] > 0
        assert {"steps", "state_violations", "input_violations", "infeasible"} <= set(c)


def _multistage_tree_and_peer(r):
    """The results contract of issue 41: the tree, and do-mpc's side when it is installed."""
    assert r["tree"]["scenarios"] == 9 and r["tree"]["variables"] == 1240
    peer = r["do_mpc"]
    assert isinstance(peer["installed"], bool)
    if peer["installed"]:
        assert {"agrees", "max_abs_du", "ratio"} <= set(peer) and peer["same_tree"]
        assert peer["max_rel_du"] <= 1e-6


def _mhe_estimators(r):
    assert set(r["rmse"]) == {"mhe", "ekf", "luenberger"} and all(len(v) == 4 for v in r["rmse"].values())
    assert {"median", "p99"} <= set(r["latency_us"]) and r["consistency"]["mhe"] == 1.0


def _camera_estimators(r):
    names = {"luenberger", "kalman", "mhe", "mhe_fresh", "mhe_fresh_ekf_arrival"}
    for key in ("inside_R_est", "always_inside_R_est"):
        assert set(r[key]) == {"per_step", "fps60"} and all(set(v) == names for v in r[key].values())
        assert all(0 <= e["value"] <= 1 and len(e["wilson95"]) == 2 for v in r[key].values() for e in v.values())
    # the MHE told which frames are new never sees a repeated frame as a measurement: no fault
    assert not any(r["mhe_faults"]["per_step"].values()) and r["mhe_faults"]["fps60"]["mhe_fresh"] == 0


CONTRACTS = {
    "nmpc_multistage_vs_dompc": (_multistage_tree_and_peer,),
    "mhe_cartpole": (_mhe_estimators,),
    "mhe_ch9_camera": (_camera_estimators,),
    "scale_chain_of_masses": (_ladder_cases,),
    "quadrotor_hover_robust": (_quadrotor_closed_loops,),
    "s3_4_3_rollout_vs_clqr84": (_rollout_ran,),
    **{sid: (_lpv_mc,) for sid in LPV_MC},
    **{sid: (_all_claims_hold_even_fast,) for sid in CH6},
    "ex2_2_duality_reformulation": (_duality_interval,),
    **{sid: (_icl_cases,) for sid in ICL},
    "s9_4_2_mujoco_catches": (_catch_cases,),
    "s10_4_2_strategy_trajectories": (_strategy_outcomes,),
    "s10_4_3_strategy_100_trials": (_strategy_table,),
    "s9_3_3_camera_noise_histogram": (_noise_cases,),
    "s7_5_1_lrbf_dsf_probability": (_lrbf_cases,),
    "s7_5_2_lrbf_performance_loss": (_lrbf_cases,),
}


@pytest.mark.parametrize("scenario_id", scenarios.ids())
def test_scenario_runs_in_fast_mode(scenario_id, tmp_path):
    assert main(["run", scenario_id, "--fast", "--seed", "1", "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["scenario"] == scenario_id and results["fast"] is True and results["seed"] == 1
    assert set(CONTRACTS) <= set(scenarios.ids())
    for key in REQUIRED_KEYS.get(scenario_id, []):
        assert key in results, key
    # its declared claims: the guarantees are measured and hold in every mode (casadi_rmpc.experiments.claims);
    # a published number may be out of a fast run's reach (fewer horizons, coarser grids)
    checks = results["claim_checks"]
    assert [c["name"] for c in checks] == [c.name for c in scenarios.load(scenario_id).CLAIMS] and checks
    broken = [(c["name"], c.get("error")) for c in checks if c["kind"] == "guarantee" and c["holds"] is not True]
    assert not broken, broken
    if "roa_contains" in results:
        check_lti_roa_claims(results)
    if "roa_volume" in results:
        volumes = [v for v in results["roa_volume"].values() if not isinstance(v, (list, dict))]
        assert volumes and all(isinstance(v, (int, float)) and v >= 0 for v in volumes), results["roa_volume"]
    for contract in CONTRACTS.get(scenario_id, ()):
        contract(results)
    pngs = list(tmp_path.glob("*.png"))
    assert pngs, "a scenario writes at least one figure"


def test_sets_p2_25_contract(tmp_path):
    main(["run", "sets_p2_25", "--out", str(tmp_path)])
    r = json.loads((tmp_path / "results.json").read_text())
    for key in ("mrpi", "max_rpi"):
        assert set(r[key]) >= {"A", "b", "iterations", "converged"}
        assert r[key]["converged"] and r[key]["independently_verified"]
    assert len(r["tightened_state_sets"]) == r["N"] - 1
    vols = r["volumes"]["tightened_state_sets"]
    assert all(a > b for a, b in zip(vols, vols[1:]))  # the tube shrinks along the horizon


def test_cli_list_and_unknown(capsys):
    assert main(["list"]) == 0
    assert "sets_p2_25" in capsys.readouterr().out.split()
    assert main(["run", "no_such_scenario"]) == 2
