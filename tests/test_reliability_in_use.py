"""Reliability as a user meets it: concurrent runs, real signals, damaged files,
unusable output folders, checkpoints that are data. Every case through subprocess."""
from __future__ import annotations

import csv
import json
import os
import pickle
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from orchestrator.cosim.scenario import DEFAULT_STEP
from conftest import run_cli
from support.signals import default_stop_signals  # tests/ is on sys.path

pytestmark = pytest.mark.slow


def _start(*args, cwd, env=None):
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
                            env={**os.environ, "MPLBACKEND": "Agg", **(env or {})},
                            preexec_fn=default_stop_signals)


def _wait_for(path: Path, timeout=120.0):
    t0 = time.time()
    while not path.exists():
        assert time.time() - t0 < timeout, f"{path} never appeared"
        time.sleep(0.05)


def _rows_consistent(path: Path) -> int:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows and all(len(r) == len(rows[0]) for r in rows), "malformed rows"
    times = [float(r[0]) for r in rows[1:]]
    assert times == sorted(times) and len(set(times)) == len(times)
    return len(rows) - 1


def _listed_files_exist_and_only_they(out: Path) -> dict:
    s = json.loads((out / "summary.json").read_text())
    present = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert sorted(s["files"]) == present, (s["files"], present)
    return s


# ---- concurrency --------------------------------------------------------------------------
def test_a_folder_another_live_run_writes_is_refused(tmp_path, fmu_paths):
    out = tmp_path / "shared"
    first = _start("run", "--duration", "15", "--no-plots", "--out", out, cwd=tmp_path)
    _wait_for(out / ".stretcher-fmi.lock")
    second = run_cli("run", "--duration", "2", "--no-plots", "--out", str(out), cwd=tmp_path)
    assert second.returncode == 2
    assert len(second.stderr.strip().splitlines()) == 1
    assert "being written by another run" in second.stderr and str(first.pid) in second.stderr
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert _rows_consistent(out / "results.csv") == round(15 / DEFAULT_STEP) + 1  # t = 0 … 15 s, one writer
    assert not (out / ".stretcher-fmi.lock").exists()
    # and once it is done, the folder is free again
    third = run_cli("run", "--duration", "1", "--no-plots", "--out", str(out), cwd=tmp_path)
    assert third.returncode == 0, third.stderr


def test_runs_started_together_without_out_get_folders_of_their_own(tmp_path, fmu_paths):
    procs = [_start("run", "--duration", "2", "--no-plots", "--json", cwd=tmp_path) for _ in range(3)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [e for _, e in outs]
    folders = sorted((tmp_path / "runs").iterdir())
    assert len(folders) == 3
    for f in folders:
        assert _rows_consistent(f / "results.csv") == round(2 / DEFAULT_STEP) + 1
        _listed_files_exist_and_only_they(f)


# ---- folders hold one run -----------------------------------------------------------------
def test_a_rerun_leaves_no_file_of_the_earlier_run(tmp_path, fmu_paths):
    out = tmp_path / "r"
    assert run_cli("run", "--duration", "2", "--out", str(out)).returncode == 0
    assert (out / "psd.png").exists()
    (out / "notes.txt").write_text("the user's own file")
    p = run_cli("run", "--duration", "1", "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert not (out / "psd.png").exists() and not (out / "time_histories.png").exists()
    assert (out / "notes.txt").read_text() == "the user's own file"  # never ours to remove
    s = json.loads((out / "summary.json").read_text())
    assert s["files"] == ["results.csv", "summary.json"] and s["partial"] is False
    assert _rows_consistent(out / "results.csv") == round(1 / DEFAULT_STEP) + 1


# ---- signals ------------------------------------------------------------------------------
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_a_stop_signal_keeps_the_results_so_far(sig, code, tmp_path, fmu_paths):
    out = tmp_path / "r"
    # a drive far longer than the wait: at the 2 ms default 60 s take about 6 s
    p = _start("run", "--duration", "300", "--out", out, cwd=tmp_path)
    time.sleep(6.0)  # FMUs loaded, some seconds simulated
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert "results so far kept" in err and "Traceback" not in err
    s = _listed_files_exist_and_only_they(out)
    assert s["partial"] is True and 0 < s["duration_s"] < 300
    n = _rows_consistent(out / "results.csv")
    assert n == pytest.approx(s["duration_s"] / DEFAULT_STEP + 1, abs=1)
    assert not (out / ".stretcher-fmi.lock").exists()


def test_sigterm_to_compare_with_workers_ends_every_process(tmp_path, fmu_paths):
    out = tmp_path / "c"
    p = _start("compare", "--duration", "60", "--jobs", "2", "--out", out, cwd=tmp_path)
    time.sleep(8.0)
    children = _children(p.pid)
    assert children, "no worker processes seen"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    t0 = time.time()
    while any(_alive(c) for c in children) and time.time() - t0 < 10:
        time.sleep(0.2)
    assert not [c for c in children if _alive(c)], "workers outlived the parent"
    rep = json.loads((out / "compare.json").read_text())
    assert rep["partial"] is True


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


# ---- checkpoints are data -----------------------------------------------------------------
def test_a_crafted_pickle_checkpoint_runs_no_code(tmp_path):
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))
    ckpt = tmp_path / "evil.ckpt"
    ckpt.write_bytes(pickle.dumps(Payload()))
    p = run_cli("optimize", "--var", "kz=2000:20000", "--resume", "--checkpoint", str(ckpt),
                "--out", str(tmp_path / "o"), "--duration", "2")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "cannot read checkpoint" in p.stderr
    assert not marker.exists()


def test_an_edited_checkpoint_is_refused_and_an_intact_one_resumes(tmp_path, fmu_paths):
    out = tmp_path / "o"
    args = ["optimize", "--isolator", "Damped", "--var", "kz=2500:20000", "--var", "cz=100:2000",
            "--objective", "efficiency-gravel", "--max-static-mm", "150", "--pop", "4",
            "--duration", "2", "--screen", "linear", "--rerun", "0", "--out", str(out)]
    assert run_cli(*args, "--gens", "1").returncode == 0
    ckpt = out / "optimize.ckpt"
    doc = json.loads(ckpt.read_text())
    assert doc["format"] == "stretcher-fmi optimize checkpoint" and doc["generations"]
    good = ckpt.read_text()
    doc["generations"][0] = list(reversed(doc["generations"][0]))  # not what the GA asked
    ckpt.write_text(json.dumps(doc))
    p = run_cli(*args, "--gens", "2", "--resume")
    assert p.returncode == 2 and "digest" in p.stderr, p.stderr
    ckpt.write_text(good)
    p = run_cli(*args, "--gens", "2", "--resume", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["generations_done"] == 2


# ---- nothing left behind, damaged files, unusable folders ----------------------------------
def test_a_system_run_leaves_no_temporary_folder(tmp_path, fmu_paths):
    ssp = tmp_path / "s.ssp"
    assert run_cli("export-ssp", str(ssp), "--duration", "1").returncode == 0
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--system", str(ssp),
                        "--duration", "1", "--no-plots", "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, env={**os.environ, "TMPDIR": str(tmpdir)})
    assert p.returncode == 0, p.stderr
    assert list(tmpdir.iterdir()) == []


def test_export_onto_a_folder_is_refused_and_leaves_nothing(tmp_path, fmu_paths):
    target = tmp_path / "x.ssp"
    target.mkdir()
    p = run_cli("export-ssp", str(target))
    assert p.returncode == 2 and "is a folder" in p.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.ssp"] and not any(target.iterdir())


def test_a_truncated_fmu_inside_an_ssp_is_one_line(tmp_path, fmu_paths):
    ssp = tmp_path / "s.ssp"
    assert run_cli("export-ssp", str(ssp), "--duration", "1").returncode == 0
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, data[: len(data) // 3] if item.filename.endswith("Occupant.fmu") else data)
    p = run_cli("run", "--system", str(broken), "--duration", "1", "--no-plots", "--out", str(tmp_path / "r"))
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert "resources/Occupant.fmu is damaged" in p.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("where, needle", [
    (lambda t: t / "file.txt" / "sub", "not a folder"),
    (lambda t: Path("/proc/stretcher-fmi-out"), "cannot create the folder"),
])
def test_an_unusable_out_is_refused_before_the_drive(where, needle, tmp_path, fmu_paths):
    (tmp_path / "file.txt").write_text("x")
    t0 = time.perf_counter()
    p = run_cli("run", "--duration", "600", "--no-plots", "--out", str(where(tmp_path)))
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert time.perf_counter() - t0 < 60  # not after a 600 s drive


@pytest.mark.parametrize("command", [["run", "--duration", "1", "--no-plots"], ["params"],
                                     ["export-ssp", "x.ssp"]])
def test_a_mount_too_soft_to_carry_its_load_is_bad_input_everywhere(command, tmp_path):
    p = run_cli(*command, "--set", "Isolator.kz=0", cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert "gives no static deflection" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert sorted(os.listdir(tmp_path)) == []


# ---- the FMU cache heals itself ---------------------------------------------------------------
def test_a_damaged_cache_is_rebuilt_with_a_note(tmp_path):
    cache = tmp_path / "cache"
    env = {"STRETCHER_FMI_CACHE": str(cache)}

    def run(out):
        p = _start("run", "--duration", "0.5", "--no-plots", "--json", "--out", tmp_path / out,
                   cwd=tmp_path, env=env)
        stdout, stderr = p.communicate(timeout=600)
        return p.returncode, stdout, stderr
    code, first, _ = run("a")
    assert code == 0
    (folder,) = cache.glob("fmus-*")
    fmu = folder / "WireRope.fmu"
    # a truncated cached FMU, then an emptied one: each rebuilt, and the results the same
    for damage in (lambda b: b[: len(b) // 2], lambda b: b""):
        fmu.write_bytes(damage(fmu.read_bytes()))
        code, again, err = run("b")
        assert code == 0, err
        assert "the cached WireRope.fmu is damaged" in err and "rebuilding" in err
        assert json.loads(again)["deck"]["aw_z"] == json.loads(first)["deck"]["aw_z"]
    # a truncated binary in the FMU's unpacked folder is unpacked again
    binaries = sorted((folder / "WireRope.fmu.d" / "binaries" / "linux64").glob("*.so"))
    assert binaries
    binary = binaries[0]
    binary.write_bytes(binary.read_bytes()[:1000])
    code, again, err = run("c")
    assert code == 0, err
    assert json.loads(again)["deck"]["aw_z"] == json.loads(first)["deck"]["aw_z"]


def test_an_evaluation_whose_default_plot_cannot_be_written_still_reports(tmp_path):
    import math
    csv_path = tmp_path / "seat.csv"
    csv_path.write_text("time,pelvis_az\n" + "".join(
        f"{k / 200:.4f},{0.5 * math.sin(2 * math.pi * 5 * k / 200):.6f}\n" for k in range(4000)))
    (tmp_path / "seat_third_octave.png").mkdir()  # where the default plot would go
    p = run_cli("evaluate", str(csv_path), "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    # a 5 Hz sine of 0.5 m/s² peak: a_w = |Wk(5 Hz)| · 0.5/√2 = 1.039 · 0.354 (ISO 2631-1 table)
    (channel,) = rep.values()
    assert channel["aw"] == pytest.approx(1.039 * 0.5 / math.sqrt(2), rel=0.02)
    assert "plot: not written" in p.stderr and "seat_third_octave.png" in p.stderr
