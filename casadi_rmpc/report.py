"""``casadi-rmpc report``: run registered scenarios and write ``REPORT.md`` and an ``index.html``
gallery: per scenario its title, the text's claim, the verdict its own ``claims`` give, the
figures, wall time, seed and the package version.

Verdicts come from each scenario's results, never from here: a scenario's ``claims`` dict holds
the text's statement (``text``) and boolean checks of its own measured results; "reproduced"
means every boolean claim holds, "differs" lists those that do not, a scenario that records no
boolean claim says so, and one that raises is reported as failed with its error (the report
still completes). Scenarios run one after another in worker processes of ``run_campaign``
(local processes or a Dask cluster); a campaign scenario then runs its own campaign in-process.
"""

from __future__ import annotations

import html
import time
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .errors import UnknownScenarioError

__all__ = ["ScenarioTask", "verdict", "run_report", "write_report"]


def verdict(results: dict) -> tuple[str, list]:
    """("reproduced" | "differs" | "no claim recorded", the claims that fail)."""
    claims = results.get("claims") or {}
    checks = {k: v for k, v in claims.items() if isinstance(v, bool)}
    if not checks:
        return "no claim recorded", []
    failing = sorted(k for k, v in checks.items() if not v)
    return ("differs" if failing else "reproduced"), failing


@dataclass(frozen=True)
class ScenarioTask:
    """A picklable campaign task: ``task(i)`` runs scenario ``ids[i]`` into ``out/<id>``."""

    ids: tuple
    out: str
    fast: bool
    seed: int

    def __call__(self, i: int) -> dict:
        import inspect

        from . import scenarios
        from .cli import run_scenario

        sid = self.ids[int(i)]
        module = scenarios.load(sid)
        campaign = {"workers": 1} if "workers" in inspect.signature(module.run).parameters else {}
        t0 = time.perf_counter()
        folder = Path(self.out) / sid
        try:
            results = run_scenario(sid, self.fast, self.seed, folder, force=True, **campaign)
        except Exception as exc:  # noqa: BLE001 - a failing scenario is reported, the report goes on
            return {"id": sid, "status": "failed", "error": f"{type(exc).__name__}: {exc}"[:500],
                    "wall_time_s": time.perf_counter() - t0, "summary": module.SUMMARY}
        v, failing = verdict(results)
        claims = results.get("claims") or {}
        return {"id": sid, "status": "complete", "summary": module.SUMMARY, "verdict": v, "failing": failing,
                "text": claims.get("text"), "wall_time_s": results.get("wall_time_s"),
                "figures": [str(f) for f in results.get("figures", [])]}


def run_report(out, *, fast: bool = False, only=None, seed: int = 0, workers=None, scheduler=None) -> list[dict]:
    """Run the scenarios (all, or ``only``) and write the report into ``out``; returns the entries."""
    from . import scenarios
    from .montecarlo import run_campaign

    ids = tuple(only) if only else tuple(scenarios.ids())
    unknown = [i for i in ids if i not in scenarios.REGISTRY]
    if unknown:
        raise UnknownScenarioError(scenarios.unknown_message(unknown[0]))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    task = ScenarioTask(ids, str(out), fast, seed)
    res = run_campaign(task, list(range(len(ids))), workers=workers, scheduler=scheduler, desc="report")
    entries = []
    for i, sid in enumerate(ids):
        if i in res.results:
            entries.append(res.results[i])
        else:  # the worker itself died: still one line of the report
            entries.append({"id": sid, "status": "failed", "error": res.failures[i].strip().splitlines()[-1],
                            "summary": scenarios.load(sid).SUMMARY})
    write_report(entries, out, fast=fast, seed=seed)
    return entries


def _figure_path(out: Path, sid: str, fig: str) -> str:
    p = Path(fig)
    if p.is_absolute():
        try:
            return str(p.relative_to(out.resolve()))
        except ValueError:
            return str(p)
    return fig if (out / fig).exists() else f"{sid}/{p.name}"


def write_report(entries: list, out, *, fast: bool, seed: int) -> None:
    """REPORT.md and index.html for ``entries`` (see ``run_report``)."""
    out = Path(out)
    mode = "fast" if fast else "full"
    lines = [f"# casadi_rmpc reproduction report ({mode} mode, seed {seed}, version {__version__})", "",
             "| scenario | what | the text | verdict | wall time |", "|---|---|---|---|---|"]
    for e in entries:
        if e["status"] != "complete":
            v = f"**failed**: {e.get('error', '')}"
        else:
            v = e["verdict"] + (f" ({', '.join(e['failing'])})" if e["failing"] else "")
        wall = f"{e['wall_time_s']:.1f} s" if e.get("wall_time_s") is not None else "-"
        cell = lambda t: str(t).replace("|", "\\|").replace("\n", " ")  # noqa: E731 - Markdown table cells
        lines.append(f"| `{e['id']}` | {cell(e.get('summary', ''))} | {cell(e.get('text') or '-')} | {cell(v)} | {wall} |")
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")
    cards = []
    for e in entries:
        imgs = "".join(f'<img src="{html.escape(_figure_path(out, e["id"], f))}" width="420">'
                       for f in e.get("figures", []))
        status = e.get("verdict", "failed") if e["status"] == "complete" else f"failed: {e.get('error', '')}"
        cards.append(f"<section><h2>{html.escape(e['id'])}</h2><p>{html.escape(e.get('summary', ''))}</p>"
                     f"<p><b>{html.escape(status)}</b></p>{imgs}</section>")
    (out / "index.html").write_text(
        f"<!doctype html><html><head><meta charset='utf-8'><title>casadi_rmpc report</title></head><body>"
        f"<h1>casadi_rmpc reproduction report ({mode} mode, seed {seed}, version {html.escape(__version__)})</h1>"
        + "".join(cards) + "</body></html>\n")
