"""The picklable campaign job of §10.4.3: one (layout, strategy, plant) trial per run key."""

from __future__ import annotations

from dataclasses import dataclass

from ...experiments.montecarlo import worker_cache
from ...experiments.seeds import stream
from ...plants.rod_world import random_layout
from ...trajopt.leader import leader_nmpc
from .episode import run_trial
from .robots import STRATEGIES

__all__ = ["LeaderFollowerTrial"]


@dataclass(frozen=True)
class LeaderFollowerTrial:
    """A picklable campaign job: run key (layout index, strategy index, plant index), the plant
    index 0 for the text's model and 1 for MuJoCo; one leader NLP per worker process. ``library``: a compiled
    leader (``compile_solver(leader_nmpc(capacity=..., call_nodes=True))``'s library) that the
    workers load instead of building IPOPT interpreted; a worker that cannot see the file (a
    remote Dask worker) falls back to the interpreted solver, and every trial says which it used."""

    seed: int
    capacity: int = 96
    library: str | None = None
    #: "ipopt" (the text's converged solve) or "sqp": the few-iteration SQP with a convexified
    #: Hessian (solvers.ConvexSQPSolver, two starts), an option reported beside IPOPT
    solver: str = "ipopt"

    PLANTS = ("model", "mujoco")

    def __call__(self, run: tuple) -> dict:
        layout_id, j, plant_id = run
        cache = worker_cache("leader_follower", self.capacity, self.library, self.solver)
        if "solver" not in cache:
            cache["solver"], cache["kind"] = self._solver()
        layout = random_layout(stream(self.seed, layout_id))  # the same for every strategy and plant
        plant = None
        if self.PLANTS[plant_id] == "mujoco":
            from ...plants.rod_mujoco import MujocoRodPlant

            plant = MujocoRodPlant(layout.boxes)
        out = run_trial(STRATEGIES[j], layout, cache["solver"], plant=plant).to_dict()
        out.update(layout=[list(b) for b in layout.boxes], layout_id=layout_id, plant=self.PLANTS[plant_id],
                   leader_solver=cache["kind"])
        return out

    def _solver(self):
        from pathlib import Path

        from ...solvers import NLPSolver

        if self.solver == "sqp":
            from ...solvers import ConvexSQPSolver

            options = {"max_iterations": 30, "tol": 1e-6, "starts": 2}
            if self.library is not None and Path(self.library).exists():
                from ...codegen.compile import load_sqp

                return load_sqp(self.library, leader_nmpc(capacity=self.capacity, call_nodes=True), **options), \
                    "sqp compiled"
            return ConvexSQPSolver(leader_nmpc(capacity=self.capacity), **options), "sqp interpreted"
        if self.library is not None and Path(self.library).exists():
            from ...codegen.compile import load

            return load(self.library, leader_nmpc(capacity=self.capacity, call_nodes=True), "ipopt"), "compiled"
        return NLPSolver(leader_nmpc(capacity=self.capacity)), "interpreted"
