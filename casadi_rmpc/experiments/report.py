"""``casadi-rmpc report``: run registered scenarios and write ``REPORT.md``, ``report.json`` and
an ``index.html`` gallery: per scenario its title, its claims with the text's and the measured
value, the verdict, the figures, wall time, seed and the package version.

Verdicts come from each scenario's own ``CLAIMS`` (``casadi_rmpc.experiments.claims``), evaluated by
``casadi-rmpc run`` on its results, never from here: "reproduced" means every claim holds,
"differs" lists those that do not (or could not be measured), a scenario without claims says so,
and one that raises or runs past ``--timeout`` is reported as such (the report still completes).
Scenarios run in worker processes of ``run_campaign`` (local processes or a Dask cluster); a
campaign scenario then runs its own campaign in-process. ``make reproductions`` turns a full
report into the repository's REPRODUCTIONS.md.
"""

from __future__ import annotations

import html
import importlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from .._optional import check_extras
from ..errors import InvalidArgumentError, RunFolderError, ScenarioFailedError, UnknownScenarioError
from . import runner
from .claims import evaluate_claims
from .outputs import check_writable, now_iso, write_json

__all__ = ["ScenarioJob", "verdict", "run_report", "write_report", "claims_markdown"]


def verdict(results: dict) -> tuple[str, list]:
    """("reproduced" | "differs" | "no claim recorded", the names of the claims that do not hold)
    from the ``claim_checks`` that ``casadi-rmpc run`` evaluated (casadi_rmpc.experiments.claims); a claim
    with nothing to compare (holds None) does not hold."""
    checks = results.get("claim_checks") or []
    if not checks:
        return "no claim recorded", []
    failing = [c["name"] for c in checks if c.get("holds") is not True]
    return ("differs" if failing else "reproduced"), failing


@dataclass(frozen=True)
class ScenarioJob:
    """A picklable campaign job: ``job(i)`` runs scenario ``ids[i]`` into ``out/<id>``. With a
    ``timeout`` (seconds) it runs in a child process of its own, killed when the time is up (the
    entry then says "timeout"); without one, in the worker itself. With ``reuse``, a complete
    ``results.json`` already in ``out/<id>`` from the same mode and seed is not run again: its
    claims are evaluated anew on it (the entry says "reused")."""

    ids: tuple
    modules: tuple
    out: str
    fast: bool
    seed: int
    timeout: float | None = None
    reuse: bool = False

    def __call__(self, i: int) -> dict:
        sid = self.ids[int(i)]
        module = importlib.import_module(self.modules[int(i)])
        record = runner.ScenarioRecord.of(sid, module)
        campaign = record.runs_campaign
        t0 = time.perf_counter()
        folder = Path(self.out) / sid
        base = {"id": sid, "summary": record.summary}
        previous = _reusable(folder, sid, self.fast, self.seed) if self.reuse else None
        if previous is not None:
            previous["claim_checks"] = evaluate_claims(record.claims, previous)
            return {**_complete(base, previous), "reused": True}
        try:
            results = self._run(module, sid, folder, campaign)
        except subprocess.TimeoutExpired:
            return {**base, "status": "timeout", "error": f"no result within {self.timeout:g} s",
                    "wall_time_s": time.perf_counter() - t0}
        except Exception as exc:  # noqa: BLE001 - a failing scenario is reported, the report goes on
            return {**base, "status": "failed", "error": f"{type(exc).__name__}: {exc}"[:500],
                    "wall_time_s": time.perf_counter() - t0}
        return _complete(base, results)


    def _run(self, module, sid: str, folder: Path, campaign: bool) -> dict:
        if self.timeout is None:
            return runner.run_module(module, sid, self.fast, self.seed, folder, force=True,
                                       **({"workers": 1} if campaign else {}))
        argv = ["run", sid, "--seed", str(self.seed), "--out", str(folder), "--force",
                *(["--fast"] if self.fast else []), *(["--workers", "1"] if campaign else [])]
        cmd = [sys.executable, "-c", f"import sys; from casadi_rmpc.cli import main; sys.exit(main({argv!r}))"]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)  # its own group: a timeout kills its children too
        try:
            _, err = proc.communicate(timeout=self.timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            raise
        except KeyboardInterrupt:  # the report was interrupted: the child marks its run interrupted
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()
            raise
        if proc.returncode != 0:
            raise ScenarioFailedError(f"exit {proc.returncode}: {(err or '').strip().splitlines()[-1:] or ''}")
        results = _read_json(folder / "results.json")
        if results is None:
            raise ScenarioFailedError(f"{sid} exited 0 but its results.json is missing or not valid JSON")
        return results


def _reusable(folder: Path, sid: str, fast: bool, seed: int) -> dict | None:
    """The complete results.json of ``sid`` in ``folder`` from the same mode and seed, else None."""
    r = _read_json(folder / "results.json")
    if r is None:  # missing, or truncated by a run that was killed: not reusable, the scenario runs anew
        return None
    return r if (r.get("scenario"), r.get("fast"), r.get("seed")) == (sid, fast, seed) else None


def _read_json(path: Path) -> dict | None:
    """The JSON object in ``path``, or None when it is missing, unreadable or not a JSON object."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _complete(base: dict, results: dict) -> dict:
    """The report entry of a scenario whose results are in: verdict, claims, wall time, figures."""
    v, failing = verdict(results)
    return {**base, "status": "complete", "verdict": v, "failing": failing,
            "claims": results.get("claim_checks") or [], "wall_time_s": results.get("wall_time_s"),
            "figures": [str(f) for f in results.get("figures", [])]}


def run_report(out, registry, *, fast: bool = False, only=None, seed: int = 0, workers=None, scheduler=None,
               timeout: float | None = None, reuse: bool = False) -> list[dict]:
    """Run the scenarios of ``registry`` (id -> module path, in report order; the CLI passes
    ``casadi_rmpc.scenarios.REGISTRY``), all or ``only``, and write the report into ``out``;
    returns the entries. With ``only``, the entries of the other scenarios already in ``out/report.json``
    (from a run in the same mode and seed) are kept, so one scenario can be re-run into a full
    report. ``timeout``: seconds per scenario; ``reuse``: evaluate the claims of results already in
    ``out`` instead of running again (see ``ScenarioJob``)."""
    from .montecarlo import run_campaign

    ids = tuple(only) if only else tuple(registry)
    unknown = [i for i in ids if i not in registry]
    if unknown:
        raise UnknownScenarioError(f"unknown scenario {unknown[0]!r}; known: {', '.join(registry)}")
    if timeout is not None and not timeout > 0:
        raise InvalidArgumentError(f"timeout must be positive seconds; got {timeout}")
    out = Path(out)
    check_writable(out, "--out")  # before any scenario runs, not after the first one
    if scheduler is not None and isinstance(scheduler, str):
        check_extras(("dist",), "report --scheduler")
    if reuse:
        reusable = [sid for sid in ids if _reusable(out / sid, sid, fast, seed)]
        if not reusable:  # an empty or foreign folder would silently become a whole new run
            mode = "fast" if fast else "full"
            raise RunFolderError(f"--reuse: {out} holds no complete {mode}-mode results of seed {seed} for "
                                 f"{'these scenarios' if only else 'any scenario'}; run the report without --reuse")
    task = ScenarioJob(ids, tuple(registry[sid] for sid in ids), str(out), fast, seed, timeout, reuse)
    try:
        res = run_campaign(task, list(range(len(ids))), workers=workers, scheduler=scheduler, desc="report")
    except KeyboardInterrupt:
        _mark_interrupted(out, ids)
        raise
    fresh = {}
    for i, sid in enumerate(ids):
        if i in res.results:
            fresh[sid] = res.results[i]
        else:  # the worker itself died: still one line of the report
            fresh[sid] = {"id": sid, "status": "failed", "error": res.failures[i].strip().splitlines()[-1],
                          "summary": importlib.import_module(registry[sid]).SUMMARY}
    kept = _previous_entries(out, fast, seed) if only else {}
    entries = [fresh.get(sid) or kept[sid] for sid in registry if sid in fresh or sid in kept]
    write_report(entries, out, fast=fast, seed=seed)
    return entries


def _mark_interrupted(out: Path, ids) -> None:
    """After Ctrl-C: every scenario folder whose run.json still says running (its process was
    stopped before it could say so) is marked interrupted; REPORT.md and report.json are left as
    they were (a previous report into the same folder is not lost)."""
    for sid in ids:
        path = out / sid / "run.json"
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if record.get("status") == "running":
            record.update(status="interrupted", finished=now_iso(),
                          error="the report was interrupted")
            write_json(path, record)


def _previous_entries(out: Path, fast: bool, seed: int) -> dict:
    data = _read_json(out / "report.json")
    if data is None:  # a truncated previous report keeps nothing
        return {}
    if data.get("fast") != fast or data.get("seed") != seed:
        return {}
    return {e["id"]: e for e in data.get("entries", [])}


def _figure_path(out: Path, sid: str, fig: str) -> str:
    p = Path(fig)
    if p.is_absolute():
        try:
            return str(p.relative_to(out.resolve()))
        except ValueError:
            return str(p)
    return fig if (out / fig).exists() else f"{sid}/{p.name}"


def _value(v) -> str:
    """A measured or published value for a table cell: 4 significant digits, lists shortened."""
    if isinstance(v, bool) or v is None:
        return "-" if v is None else str(v).lower()
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v[:6]) + (", ..." if len(v) > 6 else "") + "]"
    return str(v)


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


_CHECK_WORDS = {"true": "is true", "false": "is false", "within": "within ±{tol:.0%} of {text}",
                "at_least": ">= {text}", "at_most": "<= {text}", "equals": "= {text}"}


def _criterion(c: dict) -> str:
    word = _CHECK_WORDS[c["check"]]
    text, tol = _value(c.get("text")), c.get("tol") or 0.0
    out = word.format(text=text, tol=tol)
    if c["check"] in ("at_least", "at_most", "equals") and tol:
        out += f" (tol {tol:g})"
    return out


def claims_markdown(entry: dict) -> list[str]:
    """The claims table of one scenario: name, kind, statement, criterion, measured, holds."""
    lines = ["| claim | kind | the text / the theory | criterion | measured | holds |", "|---|---|---|---|---|---|"]
    for c in entry.get("claims", []):
        holds = {True: "yes", False: "**no**", None: "**not measured**"}[c.get("holds")]
        lines.append(f"| `{c['name']}` | {c['kind']} | {_cell(c['statement'])} | {_cell(_criterion(c))} | "
                     f"{_cell(_value(c.get('measured')))} | {holds} |")
    return lines


def write_report(entries: list, out, *, fast: bool, seed: int) -> None:
    """REPORT.md, report.json and index.html for ``entries`` (see ``run_report``)."""
    out = Path(out)
    mode = "fast" if fast else "full"
    title = f"casadi_rmpc reproduction report ({mode} mode, seed {seed}, version {__version__})"
    lines = [f"# {title}", "",
             "Generated by `casadi-rmpc report`: every claim below is declared in its scenario's module "
             "(`CLAIMS`, see `casadi_rmpc.experiments.claims`) and checked on that scenario's own `results.json`. "
             "A *guarantee* is a property the theory proves (it must hold in every run); a *reproduction* "
             "compares a published number within the stated tolerance.", ""]
    reused = sum(bool(e.get("reused")) for e in entries)
    if reused:
        lines += [f"{reused} of {len(entries)} entries were re-evaluated on the `results.json` of an earlier run in "
                  "the same mode and seed (`--reuse`, marked \"reused\"; the wall time is that run's); the others "
                  "ran for this report.", ""]
    lines += ["| scenario | what | verdict | wall time |", "|---|---|---|---|"]
    for e in entries:
        lines.append(f"| [`{e['id']}`](#{e['id']}) | {_cell(e.get('summary', ''))} | {_cell(_status(e))} | "
                     f"{_wall(e)} |")
    for e in entries:
        lines += ["", f"## {e['id']}", "", _cell(e.get("summary", "")), "", f"Verdict: {_status(e)}", ""]
        if e.get("claims"):
            lines += claims_markdown(e)
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")
    (out / "report.json").write_text(json.dumps({"title": title, "fast": fast, "seed": seed, "version": __version__,
                                                 "entries": entries}, indent=1, default=str))
    (out / "index.html").write_text(report_html(entries, out, title))


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1em}th,td{border:1px solid #ccc;padding:4px 8px;text-align:left;
vertical-align:top;font-size:.92em}th{background:#f2f2f2}nav li{margin:.15em 0}.ok{color:#1a7f37}.no{color:#b3261e;
font-weight:bold}.nm{color:#9a6700}section{border-top:2px solid #ddd;margin-top:2em}figure{display:inline-block;
margin:.5em 1em .5em 0;max-width:480px}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.85em;
color:#555}code{background:#f6f6f6;padding:0 3px}"""


def report_html(entries: list, out, title: str) -> str:
    """The report as a page a person reads: a table of contents with each scenario's verdict, then
    per scenario its claims (with column headers) and its figures with captions."""
    esc = html.escape
    holds_cell = {True: "<td class='ok'>yes</td>", False: "<td class='no'>no</td>",
                  None: "<td class='nm'>not measured</td>"}
    toc = "".join(f"<li><a href='#{esc(e['id'])}'><code>{esc(e['id'])}</code></a> — {esc(_status(e))}</li>"
                  for e in entries)
    sections = []
    for e in entries:
        rows = "".join(f"<tr><td><code>{esc(c['name'])}</code></td><td>{esc(c['kind'])}</td>"
                       f"<td>{esc(c['statement'])}</td><td>{esc(_criterion(c))}</td>"
                       f"<td>{esc(_value(c.get('measured')))}</td>{holds_cell[c.get('holds')]}</tr>"
                       for c in e.get("claims", []))
        table = ("<table><thead><tr><th>claim</th><th>kind</th><th>the text / the theory</th><th>criterion</th>"
                 f"<th>measured</th><th>holds</th></tr></thead><tbody>{rows}</tbody></table>") if rows else ""
        figs = "".join(f"<figure><a href='{esc(src)}'><img src='{esc(src)}' alt='{esc(Path(src).stem)}'></a>"
                       f"<figcaption>{esc(e['id'])}: {esc(Path(src).stem.replace('_', ' '))}</figcaption></figure>"
                       for src in (_figure_path(out, e["id"], f) for f in e.get("figures", [])))
        sections.append(f"<section id='{esc(e['id'])}'><h2><code>{esc(e['id'])}</code></h2>"
                        f"<p>{esc(e.get('summary', ''))}</p><p><b>Verdict:</b> {esc(_status(e))} · wall time "
                        f"{esc(_wall(e))}</p>{table}{figs}<p><a href='#top'>back to the contents</a></p></section>")
    return (f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{esc(title)}</title>"
            f"<style>{_CSS}</style></head><body><h1 id='top'>{esc(title)}</h1>"
            "<p>Every claim is declared in its scenario's module (<code>CLAIMS</code>) and checked on that "
            "scenario's own <code>results.json</code>: a <i>guarantee</i> must hold in every run, a "
            "<i>reproduction</i> compares a published number. The same report in Markdown: "
            "<a href='REPORT.md'>REPORT.md</a>.</p>"
            f"<nav><h2>Contents</h2><ol>{toc}</ol></nav>" + "".join(sections) + "</body></html>\n")


def _status(e: dict) -> str:
    if e["status"] == "timeout":
        return f"**timeout**: {e.get('error', '')}"
    if e["status"] != "complete":
        return f"**failed**: {e.get('error', '')}"
    return e["verdict"] + (f" (does not hold: {', '.join(e['failing'])})" if e["failing"] else "")


def _wall(e: dict) -> str:
    wall = f"{e['wall_time_s']:.1f} s" if e.get("wall_time_s") is not None else "-"
    return wall + (" (reused)" if e.get("reused") else "")
