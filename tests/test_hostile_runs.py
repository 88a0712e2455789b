"""Hostile runs, as a user meets them through the command line: user FMUs that hang, raise,
give NaN or odd variable names; edited and malformed checkpoints; real signals to real
processes at known moments (and orphans looked for in /proc); a full disk; arguments that
Python's own parsers would take. Each row of the tables drives the CLI through subprocess.

The rules these cases keep (docs/design.md, "Bounded runs and honest partial results"): a
checkpoint is a cache of work, not a source of truth; every hang is bounded and every worker
dies with its parent; a partial figure is never printed unmarked; a file that cannot be
written is a failed run naming it; a value is read strictly or refused; an error blames the
component it comes from."""
from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from conftest import run_cli
from support.signals import default_stop_signals  # tests/ is on sys.path

pytestmark = pytest.mark.slow

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "linear_isolator" / \
    "LinearMountIsolator.py"
SHORT = ["--duration", "0.5", "--no-plots"]

# ---- user FMUs built from the documented example, each broken in one way -----------------
_STEP = "return True  # no states"
_FORCE = 'return f + self.static_load[i] if a == "z" else f'
BROKEN = {
    # HANG_IN=step|get|init, HANG_AT=seconds, HANG_MARK=file written when it starts to hang
    "Hang": [("    def __init__(self, **kwargs):\n        super().__init__(**kwargs)\n",
              "    def __init__(self, **kwargs):\n        super().__init__(**kwargs)\n"
              "        if os.environ.get('HANG_IN') == 'init':\n            self._hang()\n"),
             (_STEP, "if os.environ.get('HANG_IN', 'step') == 'step' and "
                     "current_time >= float(os.environ.get('HANG_AT', '0.3')):\n"
                     "            self._hang()\n        self.t = current_time + step_size\n"
                     "        " + _STEP),
             (_FORCE, "if os.environ.get('HANG_IN') == 'get' and getattr(self, 't', 0) >= "
                      "float(os.environ.get('HANG_AT', '0.3')):\n            self._hang()\n"
                      "        " + _FORCE),
             ("    def _d(self, i, a):",
              "    def _hang(self):\n        mark = os.environ.get('HANG_MARK')\n"
              "        if mark:\n            open(mark, 'w').close()\n"
              "        if os.environ.get('HANG_DEAF'):  # as native code: no signal reaches it\n"
              "            import signal\n"
              "            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})\n"
              "        time.sleep(3600)\n\n    def _d(self, i, a):")],
    "Raise": [(_STEP, "if current_time >= 0.2:\n            raise RuntimeError('mount 3 "
                      "sensor lost at the test bench')\n        " + _STEP)],
    "Nan": [(_FORCE, "if a == 'z' and getattr(self, 't', 0) >= 0.2:\n"
                     "            return float('nan')\n        " + _FORCE),
            (_STEP, "self.t = current_time + step_size\n        " + _STEP)],
    "Comma": [('Real(f"limiter{i}_contact"',
               'Real(f"limiter{i}_contact", causality=Fmi2Causality.output, getter=lambda: 0.0))'
               '\n            self.register_variable(Real(f"extra,\\"{i}\\"_g"')],
}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict:
    """name -> a built user FMU (HangIso.fmu, ...), and Dep: one whose modelDescription
    says dependencies="99999"."""
    import re
    folder = tmp_path_factory.mktemp("user_fmus")
    source = EXAMPLE.read_text()
    out = {}
    for name, edits in BROKEN.items():
        text = "import os\nimport time\n" + source
        for old, new in edits:
            assert old in text, (name, old)
            text = text.replace(old, new, 1)
        text = text.replace("class LinearMountIsolator", f"class {name}Iso")
        script = folder / f"{name}Iso.py"
        script.write_text(text)
        p = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                            str(folder)], capture_output=True, text=True, timeout=300, cwd=folder)
        assert p.returncode == 0, p.stderr
        out[name] = folder / f"{name}Iso.fmu"
    dep = folder / "DepIso.fmu"
    with zipfile.ZipFile(out["Comma"]) as src, zipfile.ZipFile(dep, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = re.sub(r'(<Unknown index="\d+")', r'\1 dependencies="99999"',
                              data.decode(), count=1).encode()
            dst.writestr(info, data)
    out["Dep"] = dep
    return out


def _start(*args, cwd, env=None):
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
                            env={**os.environ, "MPLBACKEND": "Agg", **(env or {})},
                            preexec_fn=default_stop_signals)


def _wait_for(path: Path, proc, timeout=120.0):
    t0 = time.time()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout, f"{path} never appeared"
        time.sleep(0.05)


def _descendants(pid: int) -> list[int]:
    """Every live process below pid (from /proc)."""
    kids = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            kids.setdefault(int(fields[1]), []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for child in kids.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _none_left(pids, within=10.0) -> list[int]:
    t0 = time.time()
    while any(_alive(p) for p in pids) and time.time() - t0 < within:
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _files_listed_are_the_files_there(out: Path) -> dict:
    s = json.loads((out / "summary.json").read_text())
    present = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert sorted(s["files"]) == present, (s["files"], present)
    return s


# ---- one command, one line: the table ----------------------------------------------------
def _ckpt(tmp_path, edit):
    """A one-generation optimize study in tmp_path/o and its checkpoint, edited by `edit`
    (doc, digest) -> text; returns the arguments that resume it."""
    from orchestrator.studies.optimize import _digest
    out = tmp_path / "o"
    args = ["optimize", "--isolator", "Damped", "--var", "kz=2500:20000", "--var",
            "cz=100:2000", "--objective", "efficiency-gravel", "--max-static-mm", "150",
            "--pop", "4", "--duration", "2", "--screen", "linear", "--rerun", "0",
            "--out", str(out)]
    p = run_cli(*args, "--gens", "1")
    assert p.returncode == 0, p.stderr
    ckpt = out / "optimize.ckpt"
    doc = json.loads(ckpt.read_text())
    ckpt.write_text(edit(doc, lambda d: _digest(d["fingerprint"], d["evaluations"],
                                                d["generations"])))
    return args + ["--gens", "2", "--resume"]


def _resigned(change):
    """An edit that changes the checkpoint and writes a digest that matches it again (the
    editor knows the format): only evaluating the designs again can tell."""
    def edit(doc, digest):
        change(doc)
        doc["digest"] = digest(doc)
        return json.dumps(doc)
    return edit


def _best_to(value):
    def change(doc):
        best = max(range(len(doc["evaluations"])),
                   key=lambda k: doc["evaluations"][k]["roads"]["gravel"]["efficiency_pct"])
        doc["evaluations"][best]["roads"]["gravel"]["efficiency_pct"] = value
    return change


def _g_csv(tmp_path):
    import math
    rows = ["time,deck_az_g,deck_az,pelvis_az_mg"]
    for k in range(4000):
        t = k / 500
        a = math.sin(2 * math.pi * 5 * t)
        rows.append(f"{t},{0.1 * a},{0.980665 * a},{100 * a}")
    path = tmp_path / "g.csv"
    path.write_text("\n".join(rows) + "\n")
    return path


def _nested(tmp_path):
    path = tmp_path / "deep.ckpt"
    path.write_text("[" * 200_000 + "]" * 200_000)
    return path


# (name, args (tmp_path, fmus) -> list, exit code, substrings of stderr, of stdout)
CASES = [
    # -- a checkpoint is a cache of work, not a source of truth
    ("checkpoint: a faked best figure, digest re-signed",
     lambda t, f: _ckpt(t, _resigned(_best_to(88.0))), 2,
     ["optimize.ckpt", "design Isolator.kz =", "gravel.efficiency_pct", "88", "not resumed"], []),
    ("checkpoint: an edit without the digest",
     lambda t, f: _ckpt(t, lambda d, dg: json.dumps(_best_to(88.0)(d) or d)), 2,
     ["optimize.ckpt", "digest"], []),
    ("checkpoint: a string metric",
     lambda t, f: _ckpt(t, _resigned(_best_to("88"))), 2,
     ["optimize.ckpt", "efficiency_pct is a str", "Isolator.kz ="], []),
    ("checkpoint: an evaluation without roads",
     lambda t, f: _ckpt(t, _resigned(lambda d: d["evaluations"][0].pop("roads"))), 2,
     ["optimize.ckpt", "evaluation 0", "no 'roads'"], []),
    ("checkpoint: a design value that is text",
     lambda t, f: _ckpt(t, _resigned(lambda d: d["evaluations"][1]["design"].update(
         {"Isolator.kz": "9000"}))), 2, ["optimize.ckpt", "design value 'Isolator.kz' is a str"], []),
    ("checkpoint: the format before the digest",
     lambda t, f: _ckpt(t, lambda d, dg: json.dumps({**d, "version": 2, "digest": None})), 2,
     ["optimize.ckpt", "version 2"], []),
    ("checkpoint: nested 200 000 deep",
     lambda t, f: ["optimize", "--var", "kz=2000:20000", "--resume", "--checkpoint",
                   str(_nested(t)), "--out", str(t / "o")], 2, ["deep.ckpt", "nested too deeply"], []),
    # -- values are read strictly, never as Python's float()/int() would
    ("study design --masses 7_5", lambda t, f: ["study", "design", "--masses", "7_5"], 2,
     ["--masses", "'7_5' is not a plain decimal"], []),
    ("study design --masses in Arabic-Indic digits",
     lambda t, f: ["study", "design", "--masses", "١٢"], 2, ["--masses", "not a plain decimal"], []),
    ("optimize --masses 7_5", lambda t, f: ["optimize", "--var", "kz=2000:20000", "--masses",
                                            "50,7_5"], 2, ["--masses", "'7_5'"], []),
    ("optimize --seed -5", lambda t, f: ["optimize", "--var", "kz=2000:20000", "--seed", "-5"], 2,
     ["--seed", "0 or more"], []),
    ("study design --seed 1_0", lambda t, f: ["study", "design", "--seed", "1_0"], 2,
     ["--seed", "not a plain whole number"], []),
    ("optimize --pop 1_6", lambda t, f: ["optimize", "--var", "kz=2000:20000", "--pop", "1_6"], 2,
     ["--pop", "not a plain whole number"], []),
    ("compare --jobs in Arabic-Indic digits", lambda t, f: ["compare", "--jobs", "٢"], 2,
     ["--jobs", "not a plain whole number"], []),
    ("study design --quantile 0_5", lambda t, f: ["study", "design", "--quantile", "0_5"], 2,
     ["--quantile", "not a plain decimal"], []),
    ("run --fmu-timeout 0", lambda t, f: ["run", "--fmu-timeout", "0"], 2,
     ["--fmu-timeout", "must be a positive number"], []),
    ("run --fmu-timeout inf", lambda t, f: ["run", "--fmu-timeout", "inf"], 2,
     ["--fmu-timeout", "not a plain decimal"], []),
    # -- an option given twice, or one that cannot be honoured, is refused
    ("compare: a second --isolator-fmu",
     lambda t, f: ["compare", "Damped", "--isolator-fmu", str(f["Raise"]), "--isolator-fmu",
                   str(f["Nan"])], 2, ["--isolator-fmu given twice"], []),
    ("run: a second --fmu-timeout",
     lambda t, f: ["run", "--fmu-timeout", "5", "--fmu-timeout", "9"], 2,
     ["--fmu-timeout given twice"], []),
    ("params --contract --plot", lambda t, f: ["params", "--contract", "--plot", str(t / "x.png")],
     2, ["--contract", "takes no --plot"], []),
    ("params --contract --set", lambda t, f: ["params", "--contract", "--set",
                                              "Isolator.kz=5000"], 2, ["takes no --set"], []),
    ("params --contract --isolator", lambda t, f: ["params", "--contract", "--isolator",
                                                   "Damped"], 2, ["takes no --isolator"], []),
    ("params --contract --road", lambda t, f: ["params", "--contract", "--road", "asphalt"], 2,
     ["takes no --road"], []),
    ("params --contract --isolator-fmu: the FMU checked",
     lambda t, f: ["params", "--contract", "--isolator-fmu", str(f["Raise"])], 0, [],
     ["RaiseIso.fmu: meets the isolator contract"]),
    ("params --contract --isolator-fmu of a broken FMU",
     lambda t, f: ["params", "--contract", "--isolator-fmu", str(f["Dep"])], 2,
     ["DepIso.fmu", "dependencies '99999'", "force1_x"], []),
    # -- the line blames what failed, in its own words
    ("a user's Isolator giving NaN",
     lambda t, f: ["run", "--isolator-fmu", str(f["Nan"]), *SHORT, "--out", str(t / "r")], 1,
     ["Isolator fmi2GetReal t=0.2 s", "force1_z is non-finite while every input of Isolator is "
      "finite", "NanIso.fmu"], []),
    ("a user's doStep that raises",
     lambda t, f: ["run", "--isolator-fmu", str(f["Raise"]), *SHORT, "--out", str(t / "r")], 1,
     ["Isolator fmi2DoStep t=0.2 s", "RuntimeError('mount 3 sensor lost at the test bench')"], []),
    ("dependencies=99999 in a user's modelDescription",
     lambda t, f: ["run", "--isolator-fmu", str(f["Dep"]), *SHORT, "--out", str(t / "r")], 2,
     ["DepIso.fmu", "<ModelStructure><Outputs> entry of 'force1_x'", "dependencies '99999'",
      "(1..90)"], []),
    ("compare: the NaN blamed on the FMU, the others kept",
     lambda t, f: ["compare", "Damped", "--isolator-fmu", str(f["Nan"]), *SHORT[:2], "--out",
                   str(t / "c")], 1, [], ["NanIso.fmu: FAILED: Isolator fmi2GetReal",
                                          "non-finite while every input of Isolator is finite",
                                          "Damped "]),
    # -- every hang is bounded
    ("a user's doStep that hangs, --fmu-timeout 2",
     lambda t, f: ["run", "--isolator-fmu", str(f["Hang"]), *SHORT, "--fmu-timeout", "2",
                   "--out", str(t / "r")], 1,
     ["Isolator fmi2DoStep t=0.3 s", "no answer within 2 s (--fmu-timeout)"], []),
    ("a user's getter that hangs, --fmu-timeout 2",
     lambda t, f: ["run", "--isolator-fmu", str(f["Hang"]), *SHORT, "--fmu-timeout", "2",
                   "--out", str(t / "r"), "--env:HANG_IN=get"], 1,
     ["Isolator fmi2GetReal", "no answer within 2 s"], []),
    ("a user's FMU that hangs while instantiated, --fmu-timeout 2",
     lambda t, f: ["run", "--isolator-fmu", str(f["Hang"]), *SHORT, "--fmu-timeout", "2",
                   "--out", str(t / "r"), "--env:HANG_IN=init"], 1,
     ["Isolator fmi2Instantiate", "no answer within 2 s"], []),
    ("a hang no signal reaches ends the process after the grace",
     lambda t, f: ["run", "--isolator-fmu", str(f["Hang"]), *SHORT, "--fmu-timeout", "1",
                   "--out", str(t / "r"), "--env:HANG_DEAF=1"], 1,
     ["Isolator fmi2DoStep t=0.3 s: no answer within 1 s (--fmu-timeout) and not "
      "interruptible; stopped"], []),
    ("compare --jobs 2: a hang times out, the other variant is kept",
     lambda t, f: ["compare", "Damped", "--isolator-fmu", str(f["Hang"]), *SHORT[:2], "--jobs",
                   "2", "--fmu-timeout", "2", "--out", str(t / "c")], 1, [],
     ["HangIso.fmu: FAILED: Isolator fmi2DoStep t=0.3 s: no answer within 2 s", "Damped "]),
    ("run: a second --isolator-fmu",
     lambda t, f: ["run", "--isolator-fmu", str(f["Raise"]), "--isolator-fmu", str(f["Nan"])], 2,
     ["--isolator-fmu given twice"], []),
    ("shock: a user FMU's hang bounded by --fmu-timeout",
     lambda t, f: ["shock", "--isolator-fmu", str(f["Hang"]), "--fmu-timeout", "2", "--out",
                   str(t / "s"), "--env:HANG_AT=0.05"], 1, [],
     ["HangIso.fmu: FAILED: Isolator fmi2DoStep t=0.05 s: no answer within 2 s (--fmu-timeout)"]),
    # -- units: a column in g is converted, and said so
    ("evaluate --column deck_az_g=Wk: converted too",
     lambda t, f: ["evaluate", str(_g_csv(t)), "--no-plot", "--column", "deck_az_g=Wk"], 0, [],
     ["note: deck_az_g: in g by its name, converted to m/s²"]),
    ("evaluate: columns named in g and mg",
     lambda t, f: ["evaluate", str(_g_csv(t)), "--no-plot"], 0, [],
     ["note: deck_az_g: in g by its name, converted to m/s² (× 9.80665)",
      "note: pelvis_az_mg: in mg by its name, converted to m/s² (× 0.00980665)"]),
]


@pytest.mark.parametrize("name, make, code, err_parts, out_parts", CASES, ids=[c[0] for c in CASES])
def test_hostile_case(name, make, code, err_parts, out_parts, tmp_path, fmus, fmu_paths):
    args = [str(a) for a in make(tmp_path, fmus)]
    env = dict(a[len("--env:"):].split("=", 1) for a in args if a.startswith("--env:"))
    args = [a for a in args if not a.startswith("--env:")]
    t0 = time.time()
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True,
                       text=True, timeout=300, cwd=tmp_path,
                       env={**os.environ, "MPLBACKEND": "Agg", **env})
    assert p.returncode == code, (p.returncode, p.stdout[-2000:], p.stderr[-2000:])
    assert "Traceback" not in p.stderr, p.stderr
    errors = [ln for ln in p.stderr.splitlines() if "error:" in ln]
    if code == 2 or (code == 1 and err_parts):
        assert len(errors) == 1, p.stderr  # one line naming the problem
    for part in err_parts:
        assert part in p.stderr, (part, p.stderr)
    for part in out_parts:
        assert part in p.stdout, (part, p.stdout)
    assert "smaller step" not in p.stderr + p.stdout or "NaN" not in name
    if args[0] == "run" and code == 2:  # refused input leaves no folder (and no lock) behind
        assert not (tmp_path / "r").exists(), sorted(os.listdir(tmp_path / "r"))
    if args[0] == "run" and code == 1 and (tmp_path / "r").exists():
        # a drive that failed keeps what it did as a signal does: marked, the failure named
        s = _files_listed_are_the_files_there(tmp_path / "r")
        assert s["partial"] is True and s["failure"] and "results so far kept" in p.stderr
        assert not (tmp_path / "r" / ".stretcher-fmi.lock").exists()
    assert time.time() - t0 < 120


def test_the_g_column_gives_the_figures_of_the_same_signal_in_m_s2(tmp_path):
    p = run_cli("evaluate", str(_g_csv(tmp_path)), "--no-plot", "--json")
    assert p.returncode == 0, p.stderr
    ch = json.loads(p.stdout)
    assert ch["deck_az_g"]["converted_from"] == "g"
    assert ch["deck_az_g"]["aw"] == pytest.approx(ch["deck_az"]["aw"], rel=1e-9)
    assert ch["pelvis_az_mg"]["aw"] == pytest.approx(ch["deck_az"]["aw"], rel=1e-9)


def test_an_intact_checkpoint_still_resumes(tmp_path, fmu_paths):
    args = _ckpt(tmp_path, lambda doc, digest: json.dumps(doc))
    p = run_cli(*args, "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["generations_done"] == 2


# ---- CSV safety ----------------------------------------------------------------------------
def test_a_comma_and_a_quote_in_a_variable_name_keep_results_csv_whole(tmp_path, fmus):
    out = tmp_path / "r"
    p = run_cli("run", "--isolator-fmu", str(fmus["Comma"]), *SHORT, "--out", str(out))
    assert p.returncode == 0, p.stderr
    with (out / "results.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert {len(r) for r in rows} == {len(rows[0])}, "a row with more fields than the header"
    assert 'Isolator.extra,"1"_g' in rows[0] and rows[0][0] == "time"
    p = run_cli("evaluate", str(out / "results.csv"), "--no-plot")  # its reader reads it back
    assert p.returncode == 0, p.stderr
    assert "deck_az" in p.stdout


# ---- signals on real processes, at known moments -------------------------------------------
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130),
                                       (signal.SIGHUP, 129)])
def test_one_signal_ends_a_run_hung_in_a_user_fmu_and_keeps_what_was_done(sig, code, tmp_path,
                                                                         fmus, fmu_paths):
    out, mark = tmp_path / "r", tmp_path / "hanging"
    p = _start("run", "--isolator-fmu", fmus["Hang"], *SHORT, "--out", out, cwd=tmp_path,
               env={"HANG_MARK": str(mark)})
    _wait_for(mark, p)
    t0 = time.time()
    p.send_signal(sig)
    stdout, err = p.communicate(timeout=30)
    assert time.time() - t0 < 10, "one signal did not end the run"
    assert p.returncode == code, err
    assert "results so far kept" in err and "Traceback" not in err
    s = _files_listed_are_the_files_there(out)
    assert s["partial"] is True and s["duration_s"] == pytest.approx(0.3, abs=0.01)
    assert "[PARTIAL]" in stdout


def _plot_worker_of(proc, timeout=60.0) -> int:
    """The pid of the run's plot worker (its only child that runs Python's -I -c)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()
        for pid in _descendants(proc.pid):
            with contextlib.suppress(OSError):
                if b"plot_worker" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    return pid
        time.sleep(0.02)
    raise AssertionError("the run started no plot worker")


def test_ctrl_c_while_plotting_keeps_the_complete_drive_and_says_so(tmp_path, fmu_paths):
    """The drive is done and its files written when the plots are awaited: Ctrl-C then ends
    the command with code 130, a line saying the drive is complete and kept, a summary that
    lists exactly the files there and says partial (a plot is missing), and no plot worker
    left. The worker is stopped (SIGSTOP) so that the command is surely still plotting."""
    out = tmp_path / "r"
    p = _start("run", "--duration", "20", "--json", "--out", out, cwd=tmp_path)
    worker = _plot_worker_of(p)
    os.kill(worker, signal.SIGSTOP)
    _wait_for(out / "summary.json", p)
    time.sleep(0.3)  # the parent waits for the stopped worker's figures
    p.send_signal(signal.SIGINT)
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted while plotting" in err and "Traceback" not in err, err
    s = _files_listed_are_the_files_there(out)
    assert s["partial"] is True and s["duration_s"] == pytest.approx(20.0)
    assert "time_histories.png" not in s["files"]
    assert json.loads(stdout) == s  # --json prints the summary as written
    with open(out / "results.csv") as f:
        last = f.readlines()[-1]
    assert float(last.split(",")[0]) == pytest.approx(20.0)  # the whole drive is there
    assert not _none_left([worker]), "the plot worker outlived the run"


def test_a_plot_worker_that_dies_costs_no_plot(tmp_path, fmu_paths):
    """The worker killed while the drive runs: the run draws both plots itself, exit 0,
    the same pictures as a run whose worker drew them."""
    out, ref = tmp_path / "killed", tmp_path / "ref"
    p = _start("run", "--duration", "20", "--out", out, cwd=tmp_path)
    os.kill(_plot_worker_of(p), signal.SIGKILL)
    stdout, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert _files_listed_are_the_files_there(out)["partial"] is False
    q = run_cli("run", "--duration", "20", "--out", str(ref))
    assert q.returncode == 0, q.stderr
    for name in ("time_histories.png", "psd.png"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


@pytest.mark.parametrize("broken, env, at, cause", [
    ("Hang", {}, 0.3, "no answer within 2 s (fmu_timeout)"),
    ("Raise", {}, 0.2, "RuntimeError('mount 3 sensor lost at the test bench')")])
def test_a_component_that_fails_mid_drive_fails_the_run_and_keeps_the_drive_so_far(
        broken, env, at, cause, tmp_path, fmus, fmu_paths):
    """A call past --fmu-timeout, or a doStep that raises, at t: exit 1 with the one error
    line, and the samples up to t kept as a signal keeps them (marked partial, the failure
    in the summary, no plots of a drive that did not finish)."""
    out = tmp_path / "r"
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--isolator-fmu",
                        str(fmus[broken]), "--duration", "0.5", "--fmu-timeout", "2", "--out",
                        str(out)], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       env={**os.environ, "MPLBACKEND": "Agg", **env})
    assert p.returncode == 1, p.stderr
    assert len([ln for ln in p.stderr.splitlines() if "error:" in ln]) == 1, p.stderr
    assert "results so far kept" in p.stderr and "Traceback" not in p.stderr, p.stderr
    s = _files_listed_are_the_files_there(out)
    assert s["partial"] is True and s["duration_s"] == pytest.approx(at, abs=0.01)
    assert cause in s["failure"]
    assert sorted(s["files"]) == ["results.csv", "summary.json"]
    assert "[PARTIAL]" in p.stdout


def test_compare_interrupted_marks_the_partial_rows_and_keeps_the_finished(tmp_path, fmus,
                                                                           fmu_paths):
    """compare --jobs 2: Damped finishes, the user's FMU hangs; one SIGTERM ends it with
    Damped's row as it is and the FMU's marked partial, and no worker outlives it."""
    out, mark = tmp_path / "c", tmp_path / "hanging"
    p = _start("compare", "Damped", "--isolator-fmu", fmus["Hang"], "--duration", "0.5",
               "--jobs", "2", "--out", out, cwd=tmp_path, env={"HANG_MARK": str(mark)})
    _wait_for(mark, p)
    time.sleep(3.0)  # Damped's half second is done by then
    workers = _descendants(p.pid)
    assert workers, "no worker processes seen"
    p.send_signal(signal.SIGTERM)
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    rows = {ln.split()[0]: ln for ln in stdout.splitlines() if ln.startswith(("Damped", "HangIso"))}
    assert "partial" not in rows["Damped"], stdout
    assert "HangIso.fmu (partial: 0.3 of 0.5 s)" in rows["HangIso.fmu"], stdout
    assert "PARTIAL: interrupted; 1 row(s) marked partial" in stdout
    rep = json.loads((out / "compare.json").read_text())
    assert rep["partial"] is True and rep["partial_variants"] == ["HangIso.fmu"]
    assert rep["variants"]["Damped"]["partial"] is False
    assert not _none_left(workers), "workers outlived the parent"


def test_compare_interrupted_on_our_own_variants_marks_the_rows(tmp_path, fmu_paths):
    out = tmp_path / "c"
    # a drive long enough that the signal lands in it, however fast this machine is
    p = _start("compare", "Damped", "--duration", "600", "--out", out, cwd=tmp_path)
    time.sleep(7.0)  # some seconds driven
    p.send_signal(signal.SIGTERM)
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    row = next(ln for ln in stdout.splitlines() if ln.startswith("Damped"))
    assert "(partial: " in row and " of 600 s)" in row, stdout
    assert "PARTIAL:" in stdout


@pytest.mark.parametrize("command", [
    ["compare", "Damped", "--isolator-fmu", "{hang}", "--duration", "0.5", "--jobs", "2"],
    ["optimize", "--isolator", "Damped", "--var", "kz=2500:20000", "--pop", "4", "--gens", "1",
     "--duration", "20", "--max-static-mm", "150", "--jobs", "2"],
    ["rig", "--input", "sine", "--freqs", "1:20:60", "--isolator", "Damped,WireRope,TwoStage",
     "--jobs", "2"],
], ids=["compare --jobs 2", "optimize --jobs 2", "rig --jobs 2"])
def test_workers_die_with_a_parent_killed_outright(command, tmp_path, fmus, fmu_paths):
    args = [str(fmus["Hang"]) if a == "{hang}" else a for a in command]
    p = _start(*args, "--out", tmp_path / "o", cwd=tmp_path,
               env={"HANG_MARK": str(tmp_path / "hanging")})
    t0 = time.time()
    while len(_descendants(p.pid)) < 2:
        assert p.poll() is None, p.communicate()
        assert time.time() - t0 < 120, "no workers started"
        time.sleep(0.1)
    time.sleep(2.0)  # the workers are busy
    workers = _descendants(p.pid)
    p.kill()
    p.communicate(timeout=30)
    assert not _none_left(workers, within=5.0), "workers outlived a parent killed with SIGKILL"


def test_a_sigterm_to_optimize_keeps_the_generations_done_and_they_resume(tmp_path, fmu_paths):
    out = tmp_path / "o"
    args = ["optimize", "--isolator", "Damped", "--var", "kz=2500:20000", "--var", "cz=100:2000",
            "--objective", "efficiency-gravel", "--max-static-mm", "150", "--pop", "4",
            "--duration", "2", "--screen", "linear", "--rerun", "0", "--jobs", "2", "--out", out]
    p = _start(*args, "--gens", "50", cwd=tmp_path)
    _wait_for(out / "optimize.ckpt", p)  # the first generation is done
    workers = _descendants(p.pid)
    p.send_signal(signal.SIGTERM)
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    rep = json.loads((out / "optimize.json").read_text())
    assert rep["partial"] is True and rep["complete"] is False and rep["generations_done"] >= 1
    assert "PARTIAL: interrupted after" in stdout and "--resume" in err
    assert "on local process pool, 2 workers" in stdout and rep["executor"] is not None
    assert not _none_left(workers)
    p = run_cli(*map(str, args), "--gens", str(rep["generations_done"] + 1), "--resume", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["generations_done"] == rep["generations_done"] + 1


STUDY = '''"""`stretcher-fmi study design` on a tiny budget: two classes, 2 s drives."""
import sys

import orchestrator.studies.design_study as d

BUDGET = d.Budget("quick", 2.0, 2, 1, 2, 1, False, 2.0, 2, 2.0, (1,))
CLASSES = tuple(c for c in d.CLASSES if c[1] in ("Damped", "SelfLevelling"))
d.run_design_study = lambda quick, ex, seed=1, progress=None, masses=d.DEFAULT_MASSES, \\
    quantile=None: d.DesignStudy(BUDGET, ex, seed, progress, masses, quantile,
                                 classes=CLASSES).run()
from orchestrator.cli.main import console_main  # noqa: E402

sys.argv = ["stretcher-fmi", *sys.argv[1:]]
console_main()
'''


def test_a_late_sigterm_to_study_design_keeps_the_verdicts(tmp_path, fmu_paths):
    script = tmp_path / "tiny_study.py"
    script.write_text(STUDY)
    out = tmp_path / "s"
    p = subprocess.Popen([sys.executable, str(script), "study", "design", "--quick", "--jobs",
                          "2", "--masses", "75", "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    for line in p.stderr:  # after the verdicts: the sensitivity step has begun
        if line.startswith("study: sensitivity"):
            break
    workers = _descendants(p.pid)
    p.send_signal(signal.SIGTERM)
    stdout, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    doc = json.loads((out / "study.json").read_text())
    assert doc["partial"].startswith("interrupted during the sensitivity")
    assert doc["verdicts"]["passive"]["variant"] == "Damped"
    assert doc["verdicts"]["adjustable passive"]["variant"] == "SelfLevelling"
    assert "passive: Damped, worst pelvis η" in stdout and "PARTIAL:" in stdout
    assert "verdicts kept in" in err
    assert not _none_left(workers)


# ---- a full disk -----------------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    """A 300 kB tmpfs: room for a short run's results.csv and one plot, not two."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {p.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_full_disk_is_a_failed_run_naming_the_file(small_disk, tmp_path, fmu_paths):
    out = small_disk / "r"
    p = run_cli("run", "--duration", "0.5", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 1, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if "error:" in ln]
    assert len(lines) == 1 and f"cannot write {out}/" in lines[0], p.stderr
    assert "No space left on device" in lines[0]
    s = _files_listed_are_the_files_there(out)
    assert s["partial"] is True and "results.csv" in s["files"]


def test_evaluate_onto_a_full_disk_names_the_plot(small_disk, tmp_path):
    big = small_disk / "filler"
    with big.open("wb") as fh:  # leave about nothing
        try:
            fh.write(b"\0" * 400_000)
        except OSError:
            pass
    p = run_cli("evaluate", str(_g_csv(tmp_path)), "--plot", str(small_disk / "g.png"))
    assert p.returncode == 1, p.stderr
    assert f"cannot write {small_disk / 'g.png'}" in p.stderr and "Traceback" not in p.stderr
