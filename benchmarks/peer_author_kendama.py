"""The author's own catch simulation (``MPC-Berkeley/kendama``), run side by side with E24 (F13).

Not part of ``casadi-rmpc bench``: the author's code needs Gurobi (its pip wheel's size-limited
licence is enough), dm_control, pytope and shapely, none of which this package depends on::

    pip install gurobipy dm_control "pycddlib<3" pytope shapely pandas matplotlib
    MUJOCO_GL=disable python -m benchmarks.peer_author_kendama --repo PATH/TO/kendama \\
        --n 50 2000 --trials 300 --string on off --out peer_author_kendama.json

The author's files are copied to a temporary folder and changed only where today's libraries
require it (each change below is applied by exact text and checked to apply):

- ``controlpy``'s ``dlqr`` by SciPy's Riccati solution (the same K); ``cv2`` and IPython unused;
- pytope 0.0.4 has no ``Polytope.contains`` (the author's fork had one): vertices inside the
  half-spaces; its ``pontryagin_difference`` indexes column vectors that numpy 2 refuses;
- Gurobi >= 10 names the entries of a 2-D MVar ``x[i,j]``; the code looks them up as Gurobi 9
  named them, by linear index ``x[k]`` (row-major). The same entries are taken here, by linear
  index, including the ones its z-velocity lookup lands on (see ``kendama.author_code``);
- dm_control's ``Environment.reset`` takes no seed; the code passes one (``initialize_episode``'s
  ``random_seed``): the reset here passes it on;
- ``--string off`` switches the string's limit off, as E24's post-swing-up cells do (the author's
  initial offsets put the ball beyond the string's 0.43 m).

Per (n, string) the script reports the success count, its Wilson interval and the per-trial
outcomes; trials are paired across n (trial k reseeds the initial state and the camera noise with
k), and McNemar's exact test compares each n with the smallest.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MARK = "PEER_AUTHOR_KENDAMA "

_DLQR = '''import scipy.linalg as _sl
def dlqr(A, B, Q, R):
    P = _sl.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A), P, None
def _contains(P, Q):
    V = Q.V.T if hasattr(Q, "V") else np.asarray(Q, float).reshape(-1, 1)
    return bool(np.all(P.A @ V <= P.b.reshape(-1, 1) + 1e-12))
def _pdiff(P, Q):
    import pytope.polytope as _pp
    b = np.array([np.ravel(P.b[i])[0] - np.ravel(Q.support(P.A[i])[0])[0] for i in range(P.A.shape[0])])
    red = _pp.redundant_inequalities(P.A, b)
    return Polytope(P.A[~red], b[~red])'''

LRC_PATCHES = [
    ("import cv2 \n", ""),
    ("from controlpy.synthesis import controller_lqr_discrete_time as dlqr", "__DLQR__"),
    ("from pytope.polytope import intersection, minkowski_sum",
     "from pytope.polytope import intersection, minkowski_sum\nimport pytope.polytope as _ppoly\n"
     "Polytope.contains = _contains\n_ppoly.pontryagin_difference = _pdiff"),
    ("    return e_x,e_u,previous_u_cup,m,epsilon",
     "    global E_UPREVIOUS\n    E_UPREVIOUS = e_uprevious\n    return e_x,e_u,previous_u_cup,m,epsilon"),
]

RUN_PATCHES = [
    ("import cv2 \n", ""),
    ("from controlpy.synthesis import controller_lqr_discrete_time as dlqr", ""),
    ("from IPython.display import clear_output \n", ""),
    ("from IPython.display import HTML\n", ""),
    ("nsamples = 50 ", "nsamples = int(sys.argv[1]) "),
    ("num_iterations = 1000 ", "num_iterations = int(sys.argv[2]) "),
    ('        env = suite.load(domain_name="kendama_catch_simulation", task_name="catch")',
     '''        import dm_env
        import kendama_catch_simulation as _kcs
        env = _kcs.catch()
        def _reset(seed=42, env=env):
            env._reset_next_step = False
            env._step_count = 0
            with env._physics.reset_context():
                env._task.initialize_episode(env._physics, seed)
            return dm_env.TimeStep(dm_env.StepType.FIRST, None, None, env._task.get_observation(env._physics))
        env.reset = _reset
        if os.environ.get("PEER_STRING") == "off":
            env.physics.model.tendon_limited[:] = 0'''),
    ("        e_x,e_u,previous_u_cup,m,epsilon = construct_Models(",
     "        import LRC as _lrc\n        e_x,e_u,previous_u_cup,m,epsilon = construct_Models("),
    ("x0_1 = m[step].getVarByName(str(step)+ 'e_x[0]')", "x0_1 = _linear(e_x[step], 0)"),
    ("x0_2 = m[step].getVarByName(str(step)+ 'e_x['+x2index +']') ", "x0_2 = _linear(e_x[step], int(x2index))"),
    ("previous_u_cup_1 = m[step].getVarByName(str(step)+ 'e_uprevious[0]')",
     "previous_u_cup_1 = _linear(_lrc.E_UPREVIOUS[step], 0)"),
    ("previous_u_cup_2 = m[step].getVarByName(str(step)+ 'e_uprevious['+x2index +']') ",
     "previous_u_cup_2 = _linear(_lrc.E_UPREVIOUS[step], int(x2index))"),
    ("def runloop(", "OUTCOMES = []\n\n\ndef _linear(mvar, i):\n"
                    "    return [v for row in mvar.tolist() for v in row][i]\n\n\ndef runloop("),
    ("            if curr_succ:", "            OUTCOMES.append(bool(curr_succ))\n            if curr_succ:"),
    ("    p = Pool(processes=total_num_processes)", "    p = Pool(processes=total_num_processes) if multi_process else None"),
    ('    print("total time",time.time()-time_start)',
     '    print("total time",time.time()-time_start)\n'
     '    import json as _json\n'
     f'    print("{MARK}" + _json.dumps({{"n": nsamples, "trials": num_iterations, "success": success, '
     '"per_trial": OUTCOMES, "U_bar": Ubar.V.tolist(), "V_hat": Vmn.V.tolist(), "R_con": minRBar.V.tolist(), '
     '"velocity_z_at_T_mean": float(np.mean(velz_list))}))'),
]

SUITE_PATCHES = [
    ("  return common.read_model('kendama_catch_simulation.xml'), common.ASSETS",
     "  import os\n  with open(os.path.join(os.path.dirname(__file__), 'kendama_catch_simulation.xml')) as f:\n"
     "    return f.read(), common.ASSETS"),
    ("  def vel_ball_to_cup(self):", "  def vel_ball_to_cup(self):\n    return np.ravel(self._vel_ball_to_cup())\n\n"
                                    "  def _vel_ball_to_cup(self):"),
]


def _patched(src: Path, dst: Path, patches) -> None:
    text = src.read_text()
    for old, new in patches:
        if text.count(old) < 1:
            raise SystemExit(f"{src.name}: the text to change is not there (another version of the code?): {old!r}")
        text = text.replace(old, _DLQR if new == "__DLQR__" else new)
    # the values Gurobi's attributes get are numpy arrays of one element; numpy 2 refuses float() on them
    if src.name == "run_kendama_simulation.py":
        import re

        text = re.sub(r"(\.(?:LB|UB) = )(.+)$", r"\1float(np.ravel(\2)[0])", text, flags=re.M)
    dst.write_text(text)


def prepare(repo: Path, work: Path) -> Path:
    """The patched copy of the author's code in ``work``."""
    _patched(repo / "controls" / "LRC.py", work / "LRC.py", LRC_PATCHES)
    _patched(repo / "controls" / "run_kendama_simulation.py", work / "run_kendama_simulation.py", RUN_PATCHES)
    _patched(repo / "suite" / "kendama_catch_simulation.py", work / "kendama_catch_simulation.py", SUITE_PATCHES)
    shutil.copy(repo / "suite" / "kendama_catch_simulation.xml", work)
    return work / "run_kendama_simulation.py"


def run_one(script: Path, n: int, trials: int, string: str, python: str) -> dict:
    env = dict(os.environ, PEER_STRING=string, MUJOCO_GL=os.environ.get("MUJOCO_GL", "disable"))
    t0 = time.perf_counter()
    proc = subprocess.run([python, script.name, str(n), str(trials)], cwd=script.parent, env=env,
                          capture_output=True, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith(MARK)]
    if proc.returncode or not lines:
        raise SystemExit(f"the author's code failed for n = {n}: {proc.stderr.strip().splitlines()[-3:]}")
    out = json.loads(lines[-1][len(MARK):])
    out.update(string=string, wall_s=time.perf_counter() - t0)
    return out


def summarize(runs: list) -> dict:
    from scipy.stats import binomtest

    from casadi_rmpc.experiments.montecarlo import wilson_interval

    by_string: dict = {}
    for r in runs:
        by_string.setdefault(r["string"], []).append(r)
    out = {}
    for string, rs in by_string.items():
        rs.sort(key=lambda r: r["n"])
        ref = rs[0]["per_trial"]
        rows = []
        for r in rs:
            gained = sum(b and not a for a, b in zip(ref, r["per_trial"]))
            lost = sum(a and not b for a, b in zip(ref, r["per_trial"]))
            p = binomtest(gained, gained + lost, 0.5).pvalue if gained + lost else 1.0
            rows.append({"n": r["n"], "trials": r["trials"], "success": r["success"],
                         "rate": r["success"] / r["trials"], "ci95": list(wilson_interval(r["success"], r["trials"])),
                         "paired": {"gained": gained, "lost": lost, "p_value": float(p)},
                         "U_bar_half_width": max(abs(v) for v in r["U_bar"][0]),
                         "velocity_z_at_T_mean": r["velocity_z_at_T_mean"], "wall_s": r["wall_s"]})
        out[f"string_{string}"] = rows
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, required=True, help="a checkout of MPC-Berkeley/kendama")
    ap.add_argument("--n", type=int, nargs="+", default=[50, 2000])
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--string", nargs="+", choices=("on", "off"), default=["on", "off"])
    ap.add_argument("--python", default=sys.executable, help="the interpreter with the author's dependencies")
    ap.add_argument("--out", type=Path, default=Path("peer_author_kendama.json"))
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        script = prepare(a.repo, Path(tmp))
        runs = []
        for string in a.string:
            for n in a.n:
                print(f"[author's code] string {string}, n = {n}, {a.trials} trials", file=sys.stderr, flush=True)
                runs.append(run_one(script, n, a.trials, string, a.python))
    result = {"protocol": "MPC-Berkeley/kendama run_kendama_simulation.py, patched as in this module's docstring",
              "results": summarize(runs), "runs": runs}
    a.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result["results"], indent=1))
    return result


if __name__ == "__main__":
    main()
