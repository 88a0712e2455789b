"""`compare` over several roads in one command, and single-valued options given twice."""
import json

import pytest

from conftest import run_cli


@pytest.mark.parametrize("argv, named", [
    (["compare", "--road", "gravel", "--road", "asphalt"], "--road given twice (gravel, then asphalt)"),
    (["run", "--duration", "5", "--duration", "6"], "--duration given twice"),
    (["shock", "--speed", "20", "--speed", "30"], "--speed given twice"),
    (["evaluate", "x.csv", "--fs", "100", "--fs", "200"], "--fs given twice"),
])
def test_a_single_valued_option_given_twice_is_refused(argv, named, tmp_path):
    p = run_cli(*argv, "--out", str(tmp_path / "never")) if argv[0] != "evaluate" else run_cli(*argv)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and named in p.stderr
    assert "give it once" in p.stderr
    assert not (tmp_path / "never").exists()


def test_compare_road_list_refusals_before_any_work(tmp_path):
    for road, named in (("gravel,,asphalt", "an empty road in the list"),
                        ("gravel,Gravel", "'Gravel' is named twice"),
                        ("gravel,moon", "unknown road 'moon'")):
        p = run_cli("compare", "WireRope", "--road", road, "--duration", "2", "--out",
                    str(tmp_path / "never"))
        assert p.returncode == 2, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and named in p.stderr, p.stderr
        assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_compare_on_two_roads_gives_one_table_and_each_roads_files(tmp_path, fmu_paths):
    out = tmp_path / "cmp"
    p = run_cli("compare", "WireRope", "Damped", "--road", "gravel,asphalt", "--duration", "3",
                "--jobs", "2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    head = next(ln for ln in p.stdout.splitlines() if ln.startswith("variant"))
    for col in ("gravel: deck aw_z", "gravel: efficiency %", "asphalt: deck aw_z",
                "asphalt: efficiency %"):
        assert col in head
    assert "2 roads (gravel at 40 km/h, asphalt at 60 km/h)" in p.stdout
    rows = [ln for ln in p.stdout.splitlines() if ln.startswith(("WireRope", "Damped"))]
    assert len(rows) == 2
    rep = json.loads((out / "compare.json").read_text())
    assert rep["roads"] == ["gravel", "asphalt"] and rep["schema_version"] == 1
    for road, speed in (("gravel", 40.0), ("asphalt", 60.0)):
        r = rep["per_road"][road]
        assert r["scenario"]["road"] == road and r["scenario"]["speed_kmh"] == speed
        assert set(r["variants"]) == {"WireRope", "Damped"}
        header = (out / f"{road}_compare.csv").read_text().splitlines()[0]
        assert header == ("time,Vehicle.floor_az:WireRope,Occupant.deck_az:WireRope,"
                          "Vehicle.floor_az:Damped,Occupant.deck_az:Damped")
        assert (out / f"{road}_efficiency.png").read_bytes()[:4] == b"\x89PNG"
    # each road is the same run as a single-road comparison of it
    single = tmp_path / "one"
    p = run_cli("compare", "WireRope", "--road", "asphalt", "--duration", "3", "--out", str(single))
    assert p.returncode == 0, p.stderr
    one = json.loads((single / "compare.json").read_text())
    assert one["variants"]["WireRope"]["deck"]["aw_z"] == pytest.approx(
        rep["per_road"]["asphalt"]["variants"]["WireRope"]["deck"]["aw_z"], rel=1e-9)


@pytest.mark.slow
def test_summary_json_files_carry_a_schema_version(tmp_path, fmu_paths):
    from orchestrator.files import SCHEMA_VERSION
    runs = {"summary.json": ["run", "--duration", "1", "--no-plots"],
            "shock.json": ["shock", "--isolator", "Damped", "--duration", "1", "--no-plots"],
            "compare.json": ["compare", "WireRope", "--duration", "1"]}
    for name, argv in runs.items():
        out = tmp_path / name.split(".")[0]
        p = run_cli(*argv, "--out", str(out), "--json")
        assert p.returncode == 0, p.stderr
        for rep in (json.loads((out / name).read_text()), json.loads(p.stdout)):
            assert next(iter(rep)) == "schema_version" and rep["schema_version"] == SCHEMA_VERSION
