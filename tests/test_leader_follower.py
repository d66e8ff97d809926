"""Ch. 10: the joint model against rigid-body mechanics, the input inferences and (10.15) as exact
inverses, lidar and collision geometry checked independently, the NLP (10.19), the strategies'
outcomes on one layout, and bad input and faults."""

import numpy as np
import pytest

from casadi_rmpc.algorithms import leader_follower as lf
from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.systems.rod import RodParameters, follower_state, rod_transport, swap_roles
from casadi_rmpc.trajopt.leader import leader_nmpc, obstacle_cost

P = RodParameters()
CFG = lf.Config()


@pytest.fixture(scope="module")
def solver():
    return NLPSolver(leader_nmpc(capacity=48))


def test_centre_of_mass_obeys_newton(rng):
    """(10.2)-(10.3): with equal end masses the centre of mass is the rod's middle, and its
    acceleration is the total force over m whatever the torques (independent of the model's form)."""
    sys_ = rod_transport(P)
    for _ in range(20):
        S = rng.uniform(-1, 1, 6)
        w = rng.uniform(-5, 5, 6)
        a = sys_.derivative(S, w)
        th, thd, thdd = S[4], S[5], a[5]
        half = P.length / 2
        # X_cm = X_l - (L/2) cos θ, Y_cm = Y_l - (L/2) sin θ, differentiated twice
        acc_cm = np.array([a[1] + half * (np.sin(th) * thdd + np.cos(th) * thd ** 2),
                           a[3] - half * (np.cos(th) * thdd - np.sin(th) * thd ** 2)])
        axial, perp = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
        force = (w[0] + w[3]) * axial + (w[1] + w[4]) * perp
        assert np.allclose(acc_cm, force / P.mass, atol=1e-9)
        # θ̈ = (F_pl l_l - F_pf l_f + τ_l + τ_f) / J
        assert thdd == pytest.approx((w[1] * P.l_l - w[4] * P.l_f + w[2] + w[5]) / P.inertia)


def test_inferences_are_exact_inverses(rng):
    """Appendix: the follower recovers u, the leader recovers v, from one Euler step each."""
    from casadi_rmpc.algorithms.leader_follower.episode import _Model

    m = _Model(P)
    for _ in range(20):
        S = rng.uniform(-1, 1, 6)
        u, v = rng.uniform(-5, 5, 3), rng.uniform(-5, 5, 3)
        S_b = S + 0.02 * m.xdot(S, u, v)
        assert np.allclose(m.infer(S, S_b, 0.02, v, "leader"), u, atol=1e-9)
        assert np.allclose(m.infer(S, S_b, 0.02, u, "follower"), v, atol=1e-9)


def test_critical_point_inference_recovers_the_point(rng):
    """(10.20) and (10.15) invert the follower's reaction (10.8): the leader finds the point."""
    for _ in range(50):
        S = np.r_[rng.uniform(3, 8), 0.0, rng.uniform(3, 8), 0.0, rng.uniform(-np.pi, np.pi), 0.0]
        R = follower_state(S, P)[[0, 2]]
        ang, d = rng.uniform(-np.pi, np.pi), rng.uniform(0.05, CFG.d_cr - 0.01)
        crit = R + d * np.array([np.cos(ang), np.sin(ang)])
        reaction, d_true = lf.follower_reaction(R, np.array([S[0], S[2]]), crit, CFG)
        assert d_true == pytest.approx(d)
        c_hat, d_hat = lf.infer_critical_point(S, reaction[:2], CFG)
        assert np.allclose(c_hat, crit, atol=1e-9) and d_hat == pytest.approx(d)
        assert (crit - R) @ np.array([[np.cos(S[4]), -np.sin(S[4])], [np.sin(S[4]), np.cos(S[4])]]) @ reaction[:2] < 0


def test_swap_roles_keeps_the_rod():
    S = np.array([5.0, 0.3, 6.0, -0.2, 0.4, 0.1])
    T = swap_roles(S, P)
    assert np.allclose(follower_state(T, P)[[0, 2]], [S[0], S[2]])
    assert np.allclose(follower_state(T, P)[[1, 3]], [S[1], S[3]])


def test_lidar_hits_match_geometry():
    lay = lf.Layout(((5.0, 6.0, 4.0, 6.0),))
    pts = lf.lidar_scan([4.5, 5.0], lay)
    assert len(pts) > 0 and np.allclose(pts[:, 0], 5.0)  # every hit on the near face
    assert np.all(np.linalg.norm(pts - [4.5, 5.0], axis=1) <= 1.2 + 1e-12)
    ray0 = pts[np.argmin(np.abs(pts[:, 1] - 5.0))]
    assert np.allclose(ray0, [5.0, 5.0])
    assert len(lf.lidar_scan([1.0, 1.0], lay)) == 0  # out of range
    assert len(lf.lidar_scan([5.5, 5.0], lay)) == 100  # inside an obstacle: every ray at distance 0


def test_rod_collision_against_dense_sampling(rng):
    lay = lf.random_layout(np.random.default_rng(3))
    for _ in range(300):
        S = np.r_[rng.uniform(3, 8), 0.0, rng.uniform(3, 8), 0.0, rng.uniform(-np.pi, np.pi), 0.0]
        lead = np.array([S[0], S[2]])
        fol = follower_state(S, P)[[0, 2]]
        samples = lead + np.linspace(0, 1, 4001)[:, None] * (fol - lead)
        dense = any(lay.contains(q) for q in samples)
        assert lf.rod_hits(S, lay, P) == dense


def test_obstacle_memory_buffer_and_bad_returns():
    mem = lf.ObstacleMemory()
    assert mem.add([[np.nan, 1.0], [5.0, 5.0], [5.001, 5.001]]) == 1  # NaN dropped; two points share a cell
    assert len(mem) == 1
    S = np.array([5.5, 0, 5.0, 0, 0.0, 0])
    obs, mask, over = mem.buffer(S, 4, P)
    assert mask.sum() == 1 and np.allclose(obs[:2], [5.0, 5.0]) and over == 0
    obs, mask, over = lf.ObstacleMemory().buffer(S, 4, P)  # an empty cloud: nothing active
    assert mask.sum() == 0


def test_obstacle_cost_is_zero_beyond_its_radius():
    d = np.linspace(0, 1, 101)
    c = obstacle_cost(d)
    assert np.all(c[d >= 0.3] == 0) and np.all(np.diff(c[d < 0.3]) < 0)


@pytest.mark.parametrize("call_nodes", [False, True])
def test_structured_hessian_equals_the_ad_hessian(call_nodes, rng):
    """leader_nmpc's cost_hessian (2x2 blocks per rod point) and cost_gradient are exactly
    CasADi's AD Hessian and gradient of its cost, at random states, inputs and clouds with some
    points near the rod."""
    import casadi as ca

    cap = 12
    d = leader_nmpc(capacity=cap, call_nodes=call_nodes)
    ad = ca.Function("ad", [d.z, d.p], [ca.hessian(d.f, d.z)[0]])
    mine = ca.Function("mine", [d.z, d.p], [d.cost_hessian])
    ad_g = ca.Function("ad_g", [d.z, d.p], [ca.gradient(d.f, d.z)])
    mine_g = ca.Function("mine_g", [d.z, d.p], [d.cost_gradient])
    for _ in range(3):
        S = np.array([7.0, -1.0, 7.0, -0.5, 0.2, 0.1]) + rng.normal(0, 0.1, 6)
        cloud = np.c_[rng.uniform(5.0, 8.0, cap), rng.uniform(6.0, 8.0, cap)].ravel()
        p = d.pack(S, obstacles=cloud, obstacle_mask=(rng.uniform(size=cap) < 0.7).astype(float))
        z = np.r_[S, rng.uniform(-2, 2, d.n_z - 6)]
        H_ad, H = np.asarray(ad(z, p)), np.asarray(mine(z, p))
        assert np.abs(H_ad).max() > 1.0 and np.allclose(H, H_ad, atol=1e-9 * np.abs(H_ad).max())
        g_ad, g = np.asarray(ad_g(z, p)), np.asarray(mine_g(z, p))
        assert np.abs(g_ad).max() > 1.0 and np.allclose(g, g_ad, atol=1e-9 * np.abs(g_ad).max())


def test_obstacle_cost_derivatives_in_closed_form_equal_ad(rng):
    """The closed-form gradient and Hessian of ℓ(‖p - c‖) equal CasADi's AD of obstacle_cost to
    rounding, inside the radius (where the Hessian is nonzero), outside (zero) and near the centre."""
    import casadi as ca

    from casadi_rmpc.trajopt.leader import obstacle_cost_derivatives

    q, c = ca.SX.sym("q", 2), ca.SX.sym("c", 2)
    ell = obstacle_cost(ca.sqrt(ca.sumsqr(q - c) + 1e-9))
    ad = ca.Function("ad", [q, c], [ca.gradient(ell, q), ca.hessian(ell, q)[0]])
    closed = ca.Function("closed", [q, c], list(obstacle_cost_derivatives(q, c)))
    dist = np.r_[rng.uniform(0, 0.6, 200), 1e-6, 0.2999, 0.3001]
    for r in dist:
        angle = rng.uniform(0, 2 * np.pi)
        cc = rng.normal(size=2)
        qq = cc + r * np.array([np.cos(angle), np.sin(angle)])
        (g1, G1), (g2, G2) = ([np.asarray(v) for v in f(qq, cc)] for f in (ad, closed))
        scale = 1.0 + np.abs(G1).max()
        assert np.allclose(g1, g2, atol=1e-12 * scale) and np.allclose(G1, G2, atol=1e-12 * scale)
        if r > 0.3:
            assert not np.any(G2) and not np.any(g2)


def test_leader_nmpc_is_the_ocp_of_10_19(rng):
    """The leader NLP, declared through OCP.to_mpc (single shooting, a PointCost), has the cost of
    (10.19) evaluated here with numpy: Euler on (10.3) with v = K_2 u, the tracking and input terms
    on S_1..S_N, ℓ summed over the masked cloud at the rod's d points of S_1..S_N."""
    import casadi as ca

    cap, K2 = 10, 0.5
    d = leader_nmpc(capacity=cap)
    assert d.n_z == 6 + 3 * 3 and d.mpc.state_variable == slice(0, 6)
    f = ca.Function("f", [d.z, d.p], [d.f])
    model = rod_transport(P)
    Qs, Qi = np.diag([120.0, 4.0, 120.0, 4.0, 0.0, 0.01]), np.diag([0.05, 0.05, 0.01])
    target = np.array([3.0, 0.0, 3.95, 0.0, 0.0, 0.0])
    for w in (0.0, 1.0):
        S0 = np.array([7.0, -1.0, 7.0, -0.5, 0.2, 0.1]) + rng.normal(0, 0.1, 6)
        cloud = np.c_[rng.uniform(5.0, 8.0, cap), rng.uniform(6.0, 8.0, cap)]
        mask = (rng.uniform(size=cap) < 0.7).astype(float)
        us = rng.uniform(-2, 2, (3, 3))
        S, cost = S0, 0.0
        for u in us:
            S = S + 0.03 * model.derivative(S, np.r_[u, K2 * u])
            lead, th = S[[0, 2]], S[4]
            R = lead - P.length * np.array([np.cos(th), np.sin(th)])
            fol = np.array([R[0], S[1] + P.length * np.sin(th) * S[5], R[1], S[3] - P.length * np.cos(th) * S[5],
                            th + np.pi, S[5]])
            e = (1 - w) * S + w * fol - target
            cost += e @ Qs @ e + u @ Qi @ u
            for a in np.linspace(0, 1, 11):
                dist = np.sqrt(((a * lead + (1 - a) * R - cloud) ** 2).sum(axis=1) + 1e-9)
                cost += mask @ obstacle_cost(dist)
        p = d.pack(S0, obstacles=cloud.ravel(), obstacle_mask=mask, track_follower=[w])
        assert float(f(np.r_[S0, us.ravel()], p)) == pytest.approx(cost, rel=1e-12)


def test_nmpc_avoids_a_known_wall(solver):
    """(10.19): the planned rod keeps off a wall of known points that the straight path would hit."""
    cap = 48
    wall = np.c_[np.full(cap, 6.4), np.linspace(6.6, 7.8, cap)]
    S = np.array([7.5, -2.0, 7.2, 0.0, 0.1, 0.0])  # moving left, toward the wall
    free = solver.solve(S, obstacles=np.zeros(2 * cap), obstacle_mask=np.zeros(cap))
    blocked = solver.solve(S, obstacles=wall.ravel(), obstacle_mask=np.ones(cap))
    assert free.success and blocked.success
    assert blocked.u[0] > free.u[0] + 0.5 or abs(blocked.u[1] - free.u[1]) > 0.5  # it reacts to the wall


def test_three_strategies_on_one_layout(solver):
    """Figs. 10.3-10.5: no learning and no switching collide, Algorithm 7 reaches the target."""
    lay = lf.random_layout(np.random.default_rng([0, 0]))
    out = {s: lf.run_trial(s, lay, solver) for s in lf.STRATEGIES}
    assert out["no_learning"].outcome == "collision" and out["no_switching"].outcome == "collision"
    assert out["algorithm7"].outcome == "success" and out["algorithm7"].switches
    assert all(r.follower_inference_error < 1e-9 and r.leader_inference_error < 1e-9 for r in out.values())
    assert out["algorithm7"].switch_mismatches == 0


class _FailingAt:
    """A solver that fails (NaN, status 'failed') at given calls."""

    def __init__(self, solver, fail):
        self.solver, self.fail, self.calls = solver, set(fail), 0
        self.declaration = solver.declaration

    def solve(self, x, **kw):
        self.calls += 1
        sol = self.solver.solve(x, **kw)
        if self.calls in self.fail:
            import dataclasses

            from casadi_rmpc.solvers import Status

            return dataclasses.replace(sol, status=Status.FAILED, u=np.full(3, np.nan))
        return sol


def test_bad_input_and_faults(solver):
    with pytest.raises(InvalidArgumentError):
        lf.run_trial("teleport", lf.random_layout(np.random.default_rng(0)), solver)
    blocked = lf.Layout(((2.5, 3.5, 3.5, 4.5),))
    assert lf.run_trial("algorithm7", blocked, solver).outcome == "blocked_target"
    inside = lf.Layout(((7.0, 8.0, 7.0, 7.5),))
    assert lf.run_trial("algorithm7", inside, solver).outcome == "invalid_start"
    flaky = _FailingAt(solver, {3, 4})
    r = lf.run_trial("no_learning", lf.Layout(()), flaky)
    assert r.solver_failures == 2 and r.outcome in ("success", "timeout")


@pytest.fixture(scope="module")
def mujoco_rod():
    pytest.importorskip("mujoco")
    from casadi_rmpc.plants.rod_mujoco import MujocoRodPlant

    layout = lf.random_layout(np.random.default_rng([0, 0]))
    return layout, MujocoRodPlant(layout.boxes)


def test_mujoco_rod_matches_the_model(mujoco_rod, rng):
    """The MuJoCo rod integrates the text's continuous model (10.3) (against 0.1 ms Euler steps of
    it), its lidar equals the geometric one, a swap only relabels, and contacts flag collisions."""
    layout, mj = mujoco_rod
    model = lf.RodModelPlant(layout)
    S = np.array([6.0, 0.2, 7.0, -0.1, 0.3, 0.2])
    mj.reset(S)
    model.reset(S)
    assert np.allclose(mj.state(), S)
    for _ in range(3):
        u, v = rng.uniform(-1, 1, 3) * [5, 5, 0.5], rng.uniform(-1, 1, 3) * [5, 5, 0.5]
        mj.advance(u, v, 0.02)
        for _ in range(200):
            model.advance(u, v, 1e-4)
    assert np.allclose(mj.state(), model.state(), atol=2e-3)
    for p in ([6.3, 5.0], [4.5, 6.5], [3.0, 3.0]):
        a, b = mj.scan(p), lf.lidar_scan(p, layout)
        assert a.shape == b.shape and np.allclose(np.sort(a, axis=0), np.sort(b, axis=0), atol=1e-9)
    before = mj.state()
    mj.swap()
    assert np.allclose(mj.state(), swap_roles(before, P), atol=1e-12)
    mj.swap()
    mj.reset(np.array([6.0, 0.0, 6.0, -3.0, 0.0, 0.0]))  # falling onto the big obstacle's top edge
    hit_step = None
    for k in range(40):
        mj.advance(np.zeros(3), np.zeros(3), 0.01)
        if mj.collides():
            hit_step = k
            break
    assert hit_step is not None and lf.rod_hits(mj.state(), lf.Layout(tuple(np.array(layout.boxes) + [[-0.02, 0.02, -0.02, 0.02]])), P)


def test_strategies_on_mujoco(mujoco_rod, solver):
    """The same controllers on MuJoCo: Algorithm 7 succeeds where learning without switching fails."""
    from casadi_rmpc.plants.rod_mujoco import MujocoRodPlant

    layout, _ = mujoco_rod
    a7 = lf.run_trial("algorithm7", layout, solver, plant=MujocoRodPlant(layout.boxes))
    s1 = lf.run_trial("no_learning", layout, solver, plant=MujocoRodPlant(layout.boxes))
    assert a7.outcome == "success" and s1.outcome == "collision"


@pytest.mark.slow
def test_compiled_nlp_equals_interpreted(tmp_path):
    """(10.19) with the cloud penalty and its structured Hessian as call nodes, compiled
    (generated IPOPT) = interpreted."""
    from casadi_rmpc.codegen import compile_solver

    d = leader_nmpc(capacity=8, call_nodes=True)
    compiled, interpreted = compile_solver(d, tmp_path), NLPSolver(d, expand=False)
    wall = np.c_[np.full(8, 6.4), np.linspace(6.6, 7.8, 8)].ravel()
    for S in (lf.S0, np.array([7.0, -1.0, 7.0, -0.5, 0.2, 0.1])):
        a = compiled.solve(S, obstacles=wall, obstacle_mask=np.ones(8))
        b = interpreted.solve(S, obstacles=wall, obstacle_mask=np.ones(8))
        assert a.success and b.success and np.allclose(a.u, b.u, atol=1e-5)
