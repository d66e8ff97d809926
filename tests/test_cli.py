"""The CLI's contracts for a new user (F11): nothing lost or corrupt, typed errors before any work,
an interrupted run marked as such, readable listing and help."""

import json
import signal
import subprocess
import sys
import time

import pytest

from casadi_rmpc.cli import main
from casadi_rmpc.scenarios import REGISTRY

RUN = [sys.executable, "-m", "casadi_rmpc.cli"]


def test_run_folder_says_what_wrote_it_and_keeps_the_previous_result_until_done(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "ex2_2_duality_reformulation", "--out", str(out)]) == 0
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "complete" and rec["scenario"] == "ex2_2_duality_reformulation" and rec["seed"] == 0
    assert "version" in rec and (out / "results.json").exists() and not (out / "results.previous.json").exists()
    assert main(["run", "ex2_2_duality_reformulation", "--out", str(out), "--seed", "3"]) == 0
    assert json.loads((out / "results.json").read_text())["seed"] == 3


def test_two_scenarios_are_not_mixed_in_one_folder_without_force(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "ex2_2_duality_reformulation", "--out", str(out)]) == 0
    assert main(["run", "s7_4_1_support_scaling_counterexample", "--out", str(out)]) == 2
    assert "holds the outputs of 'ex2_2_duality_reformulation'" in capsys.readouterr().err
    assert main(["run", "s7_4_1_support_scaling_counterexample", "--out", str(out), "--force"]) == 0


def test_two_runs_at_once_into_one_folder_the_second_is_refused(tmp_path):
    out = tmp_path / "o"
    first = subprocess.Popen(RUN + ["run", "s7_5_1_lrbf_dsf_probability", "--fast", "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(200):  # until the first run holds the folder
            if (out / "run.json").exists():
                break
            time.sleep(0.05)
        second = subprocess.run(RUN + ["run", "s7_5_1_lrbf_dsf_probability", "--fast", "--out", str(out)],
                                capture_output=True, text=True)
        assert second.returncode == 2 and "another run is writing" in second.stderr
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)


def test_ctrl_c_prints_one_line_exits_130_and_marks_the_run_interrupted(tmp_path):
    out = tmp_path / "p"
    # a child of a background job inherits SIGINT ignored (then Python installs no handler): restore it
    proc = subprocess.Popen(RUN + ["run", "s7_5_1_lrbf_dsf_probability", "--fast", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for _ in range(400):
        if (out / "run.json").exists():
            break
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip() and "it/s" not in ln and "%|" not in ln]
    assert len(lines) == 1 and "interrupted" in lines[0] and "Traceback" not in err, lines
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "interrupted" and not (out / "results.json").exists()


@pytest.mark.parametrize("argv, message", [
    (["run", "sets_p2_25", "--seed", "-1"], "--seed"),
    (["run", "sets_p2_25", "--seed", "x"], "--seed"),
    (["run", "no_such_scenario"], "unknown scenario"),
    (["codegen", "no_such_scenario"], "unknown scenario"),
])
def test_bad_arguments_are_refused_before_any_work(argv, message, capsys):
    with pytest.raises(SystemExit) if "--seed" in argv else _noop():
        assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_out_that_is_a_file_or_unwritable_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["run", "sets_p2_25", "--fast", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["bench", "--out", "/proc/no/such/dir/bench.json"]) == 2
    assert "cannot be written" in capsys.readouterr().err


def test_list_shows_titles_and_supports_and_version(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    flagship = next(ln for ln in lines if ln.startswith("flagship_ch3_mujoco\t"))
    assert "mujoco" in flagship and "MuJoCo" in flagship
    assert any("codegen" in ln for ln in lines) and any("campaign" in ln for ln in lines)
    assert main(["list", "--ids"]) == 0
    assert "flagship_ch3_mujoco" in capsys.readouterr().out.splitlines()
    with pytest.raises(SystemExit):
        main(["--version"])
    assert "casadi-rmpc" in capsys.readouterr().out


class _noop:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_workers_only_for_campaign_scenarios(tmp_path, capsys):
    assert main(["run", "sets_p2_25", "--workers", "2", "--out", str(tmp_path / "a")]) == 2
    assert "runs no campaign" in capsys.readouterr().err
    assert not (tmp_path / "a" / "results.json").exists()


def test_report_writes_markdown_and_gallery_and_survives_a_failure(tmp_path, monkeypatch):
    import casadi_rmpc.scenarios.sets_p2_25 as broken
    from casadi_rmpc.experiments.report import run_report, verdict

    def boom(fast, seed, out):
        raise RuntimeError("deliberate")

    monkeypatch.setattr(broken, "run", boom)
    entries = run_report(tmp_path, REGISTRY, fast=True, only=["ex2_2_duality_reformulation", "sets_p2_25"], workers=1)
    by_id = {e["id"]: e for e in entries}  # in the registry's order
    assert by_id["ex2_2_duality_reformulation"]["status"] == "complete"
    assert by_id["sets_p2_25"]["status"] == "failed" and "deliberate" in by_id["sets_p2_25"]["error"]
    md = (tmp_path / "REPORT.md").read_text()
    assert "`ex2_2_duality_reformulation`" in md and "**failed**" in md
    page = (tmp_path / "index.html").read_text()
    assert "<img" in page and "ex2_2_duality_reformulation" in page
    _check_page(page, tmp_path, ["ex2_2_duality_reformulation", "sets_p2_25"])
    assert "| `feasible_interval` | reproduction |" in md  # the claims table, from the scenario's CLAIMS
    assert verdict({"claim_checks": [{"name": "a", "holds": True}, {"name": "b", "holds": False},
                                     {"name": "c", "holds": None}]}) == ("differs", ["b", "c"])
    assert verdict({"claim_checks": [{"name": "a", "holds": True}]})[0] == "reproduced"
    assert verdict({})[0] == "no claim recorded"
    assert main(["report", "--only", "no_such_scenario", "--out", str(tmp_path / "x")]) == 2
    assert main(["report", "--only", "sets_p2_25", "--timeout", "0", "--out", str(tmp_path / "x")]) == 2


def _check_page(page: str, folder, ids) -> None:
    """index.html parses; it has a contents list with every scenario and its verdict, column
    headers on every claims table, a caption under every figure, and every link and image
    resolves (to a file in the folder or an anchor on the page)."""
    from html.parser import HTMLParser

    class Page(HTMLParser):
        def __init__(self):
            super().__init__()
            self.ids, self.links, self.images, self.tags = set(), [], [], []

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            self.tags.append(tag)
            if "id" in a:
                self.ids.add(a["id"])
            if tag == "a" and "href" in a:
                self.links.append(a["href"])
            if tag == "img":
                self.images.append(a["src"])

    parsed = Page()
    parsed.feed(page)
    assert "nav" in parsed.tags and all(f"#{i}" in parsed.links for i in ids) and set(ids) <= parsed.ids
    assert parsed.tags.count("table") == parsed.tags.count("thead") and parsed.tags.count("table") >= 1
    assert parsed.tags.count("figure") == parsed.tags.count("figcaption") == len(parsed.images) >= 1
    for target in parsed.links + parsed.images:
        if target.startswith("#"):
            assert target[1:] in parsed.ids, target
        else:
            assert (folder / target).exists(), target


def test_report_times_out_in_a_child_process_and_keeps_the_other_entries(tmp_path):
    """--timeout runs each scenario in a process of its own, killed when its time is up; --only
    into an existing report replaces that scenario's entry and keeps the others."""
    import json

    from casadi_rmpc.experiments.report import run_report

    run_report(tmp_path, REGISTRY, fast=True, only=["s7_4_1_support_scaling_counterexample"], workers=1, timeout=300)
    entries = run_report(tmp_path, REGISTRY, fast=True, only=["sets_p2_25"], workers=1, timeout=0.05)
    assert [(e["id"], e["status"]) for e in entries] == [("sets_p2_25", "timeout"),
                                                        ("s7_4_1_support_scaling_counterexample", "complete")]
    assert "**timeout**" in (tmp_path / "REPORT.md").read_text()
    again = run_report(tmp_path, REGISTRY, fast=True, only=["s7_4_1_support_scaling_counterexample"], workers=1, reuse=True)
    reused = [e for e in again if e["id"] == "s7_4_1_support_scaling_counterexample"][0]
    assert reused["reused"] and reused["verdict"] == "reproduced" and "(reused)" in (tmp_path / "REPORT.md").read_text()
    assert json.loads((tmp_path / "report.json").read_text())["fast"] is True


def test_report_stops_its_workers_on_ctrl_c(tmp_path):
    """Ctrl-C (SIGINT to the report process) stops the running scenarios in the pool workers,
    marks their run.json interrupted, leaves no worker behind and exits 130."""
    import json
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "rep"
    # two scenarios of 8 s and 13 s in fast mode: under load the pool may run them one after the
    # other, so the signal goes 1 s after the first one starts, well before the report can end
    cmd = [sys.executable, "-c", "import sys; from casadi_rmpc.cli import main; sys.exit(main(sys.argv[1:]))",
           "report", "--fast", "--only", "nmpc_cartpole_swingup", "s7_5_1_lrbf_dsf_probability", "--workers", "2",
           "--out", str(out)]
    # a test run started in the background (`make test &`) inherits SIGINT ignored, and so would the
    # report: it must see Ctrl-C as a user's terminal delivers it
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120

    def statuses():
        found = {}
        for path in out.glob("*/run.json"):
            try:
                found[path.parent.name] = json.loads(path.read_text())["status"]
            except (OSError, ValueError):  # being written: read it again
                pass
        return found

    while time.time() < deadline and "running" not in statuses().values():
        time.sleep(0.2)
    # a compiler that dies of the same SIGINT is the user's Ctrl-C too (casadi_rmpc._process), so a
    # scenario interrupted in its build ends interrupted, not failed
    time.sleep(1.0)
    running = [sid for sid, st in statuses().items() if st == "running"]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    after = statuses()
    # one that finishes while the signal travels ends complete; none is left running or failed
    assert running and all(after[sid] in ("interrupted", "complete") for sid in running), (running, after)
    assert "failed" not in after.values() and "running" not in after.values(), after
    assert "interrupted" in after.values(), after


def test_export_refuses_a_scenario_without_solvers(tmp_path, capsys):
    assert main(["export", "sets_p2_25", "--out", str(tmp_path)]) == 2
    assert "no controller to export" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["export", "ex2_1_shrinking_vs_rigid", "--samples", "0"])
    assert main(["export", "casadi_rmpc.formulations:no_such_builder", "--out", str(tmp_path)]) == 2
    assert "no_such_builder" in capsys.readouterr().err


def test_export_of_a_users_own_function_writes_the_contract(tmp_path, monkeypatch):
    """`casadi-rmpc export module:function`: a user's builder, exported and verified; export.json
    per the results contract (host and cortex_m4 per controller)."""
    import json

    mod = tmp_path / "my_controllers.py"
    mod.write_text("from casadi_rmpc.formulations import shrinking_tube_mpc\n"
                   "from casadi_rmpc.formulations.problems import p2_25\n"
                   "def tube():\n"
                   "    p = p2_25()\n"
                   "    K, _ = p.system.lqr(p.Q, p.R)\n"
                   "    return shrinking_tube_mpc(p.system, K, p.W, p.X, p.U, N=3, Q=p.Q, R=p.R)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "exp"
    assert main(["export", "my_controllers:tube", "--out", str(out), "--samples", "100"]) == 0
    report = json.loads((out / "export.json").read_text())
    entry = report["controllers"]["tube"]
    host = entry["host"]
    assert host["cases"] == 100 and host["max_abs_diff"] <= 1e-7 and host["allocations_after_init"] == 0
    assert set(host["step_us"]) >= {"median", "p99"}
    assert entry["cortex_m4"] is None or {"flash_bytes", "ram_bytes", "compiler"} <= set(entry["cortex_m4"])
    assert (out / "tube" / "Makefile").exists() and (out / "tube" / "example_main.c").exists()
