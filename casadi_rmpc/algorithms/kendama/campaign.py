"""The picklable catch campaign of E24: cases (V̂(n), E_tr, start, variant) x roll-outs, with
common random numbers across cases."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InvalidArgumentError
from ...experiments.montecarlo import worker_cache
from ...experiments.seeds import stream
from ...sets import Box
from .catch import author_initial_state, catch_declaration, catch_rollout, design_catch
from .swingup import SwingUpPlan, swingup_perturbation

__all__ = ["CatchCase", "CatchCampaign"]


@dataclass(frozen=True)
class CatchCase:
    """One cell of a campaign: the noise support V̂(n) (lower, upper), the initial-error set
    E_tr (lower, upper) in the variant's coordinates, the start ("end_to_end" or "post_swingup"),
    the variant ("text" or "soft"), how V̂(n) was estimated (``support``: "ch7" for (7.23),
    "author" for ``learning.author_support``) and the catch's design choices (``choices``: "ours"
    for the text's (9.12)-(9.14), "author" for the author's code's, ``kendama.author_code``)."""

    n: int
    V_hat: tuple
    E_tr: tuple
    start: str
    variant: str
    support: str = "ch7"
    choices: str = "ours"


@dataclass(frozen=True)
class CatchCampaign:
    """A picklable ``run_campaign`` task over ``cases``: run key (case index c, roll-out r).

    Each worker process builds its plant, loads the one compiled QP per design choices from
    ``codegen_dir`` ((9.12), or the author's; declared from ``reference`` = (V̂, E_tr) bounds, the
    same in every process) and caches the designs. Roll-out r of every case draws the same initial state, swing-up perturbation and
    camera noise (common random numbers: cases differ only in what they are meant to compare)."""

    cases: tuple
    reference: tuple
    codegen_dir: str
    sigma: tuple
    seed: int
    swingup: SwingUpPlan | None = None
    x_init: tuple = ()
    record: int = 0  # roll-outs r < record keep their trace

    def __call__(self, run: tuple) -> dict:
        from ...plants import Camera
        from ...plants.cup_ball import CupBallPlant

        c, r = run
        case = self.cases[c]
        cache = worker_cache("kendama", self.codegen_dir, self.reference, self.seed)
        if ("solver", case.choices) not in cache:
            from ...codegen import compile_solver

            ref = design_catch(Box(*self.reference[0]), Box(*self.reference[1]), choices=case.choices)
            cache[("solver", case.choices)] = compile_solver(catch_declaration(ref), self.codegen_dir)
        if "plant" not in cache:
            cache["plant"] = CupBallPlant("force")
        design = cache.get(("design", c))
        if design is None:
            design = cache[("design", c)] = design_catch(Box(*case.V_hat), Box(*case.E_tr), variant=case.variant,
                                                         choices=case.choices)
        rng = stream(self.seed, r)  # the same for every case: common random numbers
        camera = Camera(np.asarray(self.sigma), seed=int(rng.integers(2 ** 31)))
        kwargs = {"record": r < self.record}
        if case.start == "end_to_end":
            if self.swingup is None:
                raise InvalidArgumentError("an end-to-end case needs the swing-up plan")
            dx0, gain = swingup_perturbation(rng)
            kwargs.update(swingup=self.swingup, swingup_x0=np.asarray(self.x_init) + dx0, swingup_gain=gain)
        else:
            kwargs["initial"] = author_initial_state(rng)
        out = catch_rollout(cache["plant"], camera, cache[("solver", case.choices)], design, **kwargs)
        return out.to_dict()
