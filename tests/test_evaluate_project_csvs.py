"""`stretcher-fmi evaluate` on the CSV files the project's own commands write,
through subprocess as a user would: run's results.csv, compare.csv, shock.csv, rig's tables.
The a_w of every channel that summary.json / compare.json also report agrees to 0.1 %."""
import csv
import json

import pytest

from conftest import run_cli

pytestmark = pytest.mark.slow  # runs the chain to get the project's own CSVs

RIGID = ("--set", "Occupant.patient_model=0")


@pytest.fixture(scope="module")
def run10(tmp_path_factory, fmu_paths):
    out = tmp_path_factory.mktemp("ev") / "run10"
    p = run_cli("run", "--duration", "10", "--no-plots", *RIGID, "--out", str(out))
    assert p.returncode == 0, p.stderr
    return out


SUMMARY_OF = {"Vehicle.floor_az": ("floor", "aw_z"), "Occupant.head_az": ("head", "aw_z"),
              **{f"Occupant.{loc}_a{a}": (loc, f"aw_{a}") for loc in ("deck", "pelvis")
                 for a in "xyz"}}


def test_evaluate_reads_a_run_folder_as_is(run10):
    p = run_cli("evaluate", str(run10 / "results.csv"), "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    summary = json.loads((run10 / "summary.json").read_text())
    for name, (block, key) in SUMMARY_OF.items():
        assert out[name]["aw"] == pytest.approx(summary[block][key], rel=1e-3), name
    weights = {n: s["weighting"] for n, s in out.items()}
    assert weights["Occupant.head_az"] == "Wj" and weights["Occupant.feet_az"] == "Wk"
    assert weights["Vehicle.mount3_ax"] == "Wd" and weights["Occupant.pelvis_az"] == "Wk"
    header = (run10 / "results.csv").read_text().splitlines()[0].split(",")
    others = [h for h in header if h.startswith("Isolator.")]
    assert len(others) == 12 and not set(others) & set(out)
    note = next(ln for ln in p.stderr.splitlines() if ln.startswith("skipped"))
    assert all(h in note for h in others)
    plot = run10 / "results_third_octave.png"
    assert f"plot: {plot}" in p.stderr.splitlines() and plot.stat().st_size > 0


def test_evaluate_table_keeps_names_apart_from_weightings(run10):
    p = run_cli("evaluate", str(run10 / "results.csv"), "--no-plot")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    row = next(ln for ln in lines if ln.startswith("Occupant.deck_az"))
    assert row.split()[:2] == ["Occupant.deck_az", "Wk"]
    summary = json.loads((run10 / "summary.json").read_text())
    assert float(row.split()[2]) == pytest.approx(summary["deck"]["aw_z"], rel=1e-3)
    # the band table names every channel distinctly (the 12 mounts were all 'Vehicle.mount')
    heads = " ".join(ln for ln in lines if ln.lstrip().startswith("f_c Hz")).split()
    assert all(f"mount{i}_a{a}" in heads for i in range(1, 5) for a in "xyz")
    assert "skipped (not accelerations by name): Isolator.defl1_z" in p.stdout


def test_short_run_gives_aw_with_a_warning(tmp_path, fmu_paths):
    out = tmp_path / "short"
    p = run_cli("run", "--duration", "1.5", "--no-plots", *RIGID, "--out", str(out))
    assert p.returncode == 0, p.stderr
    p = run_cli("evaluate", str(out / "results.csv"), "--json", "--no-plot")
    assert p.returncode == 0, p.stderr
    warn = [ln for ln in p.stderr.splitlines() if ln.startswith("warning:")]
    # 1.5 s resolves a band whose width 0.23·f_c holds 1/1.5 Hz: from 3.15 Hz up
    assert len(warn) == 1 and "bands below 3.15 Hz are unresolved" in warn[0]
    res = json.loads(p.stdout)
    summary = json.loads((out / "summary.json").read_text())
    assert res["Occupant.deck_az"]["aw"] == pytest.approx(summary["deck"]["aw_z"], rel=1e-3)
    oct_ = res["Occupant.deck_az"]["third_octave"]
    assert [fc for fc, ok in zip(oct_["centre_hz"], oct_["resolved"]) if not ok][-1] == 2.5


def test_evaluate_reads_compare_csv(tmp_path, fmu_paths):
    out = tmp_path / "cmp"
    p = run_cli("compare", "Damped", "WireRope", "--duration", "10", "--jobs", "2", *RIGID,
                "--out", str(out))
    assert p.returncode == 0, p.stderr
    p = run_cli("evaluate", str(out / "compare.csv"), "--json", "--no-plot")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    rep = json.loads((out / "compare.json").read_text())["variants"]
    for v in ("Damped", "WireRope"):  # each variant's own floor beside its deck
        for port, loc in (("Vehicle.floor_az", "floor"), ("Occupant.deck_az", "deck")):
            assert res[f"{port}:{v}"]["weighting"] == "Wk"
            assert res[f"{port}:{v}"]["aw"] == pytest.approx(rep[v][loc]["aw_z"], rel=1e-3)


def test_evaluate_reads_shock_csv(tmp_path, fmu_paths):
    out = tmp_path / "sh"
    p = run_cli("shock", "--isolator", "Damped", "--duration", "3", "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr
    path = out / "shock.csv"
    p = run_cli("evaluate", str(path), "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert {n: s["weighting"] for n, s in res.items()} == {"Vehicle.floor_az:Damped": "Wk",
                                                          "Occupant.deck_az:Damped": "Wk"}
    assert "skipped (not accelerations by name): relative_displacement_mm:Damped" in p.stderr
    assert any(ln.startswith("warning:") and "unresolved" in ln for ln in p.stderr.splitlines())
    assert (out / "shock_third_octave.png").exists()
    # the same numbers under a plain name: the label only names the variant
    rows = list(csv.reader(path.open()))
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(",".join([r[0], r[2]]) for r in [["time", "", "deck_az"]]
                               + rows[1:]) + "\n")
    q = run_cli("evaluate", str(plain), "--json", "--no-plot")
    assert json.loads(q.stdout)["deck_az"]["aw"] == res["Occupant.deck_az:Damped"]["aw"]


def test_evaluate_names_a_rig_table_for_what_it_is(tmp_path, fmu_paths):
    out = tmp_path / "rig"
    p = run_cli("rig", "--isolator", "Damped", "--freqs", "5:10:2", *RIGID, "--no-plots",
                "--out", str(out))
    assert p.returncode == 0, p.stderr
    p = run_cli("evaluate", str(out / "transmissibility.csv"))
    assert p.returncode == 2
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "frequency-domain table (column 'frequency_hz')" in err[0]
