"""The design study's figure data and figures: design_detail's spectra obey
Parseval and the 1-DOF heave of the deck, its bump stroke is the one design_eval scores, and
each figure is drawn and labelled from synthetic input (nan points, a failed road, a class
with no feasible design). Drives are on the linear screen (exact for Damped, ~1 s each)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from orchestrator.studies import design_eval, design_figures, screen
from stretcher_fmi.comfort.spectra import cross_spectra


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt
    plt.close("all")


def base_excited(f, fn, zeta):
    """|T| of a mass on a spring and damper whose base moves (closed form)."""
    r = np.asarray(f) / fn
    return np.sqrt((1 + (2 * zeta * r) ** 2) / ((1 - r * r) ** 2 + (2 * zeta * r) ** 2))


# ---- the estimator ------------------------------------------------------------------------

def test_cross_spectra_keep_parseval_and_a_known_gain_on_a_record_with_a_quiet_start():
    """White noise whose first 2 s ramp up from rest (like the road's fade-in): plain Welch
    reads its variance high (the quiet start weighs less); the padded estimate is exact, and
    y = −3x has H1 = 3 with coherence 1 at every frequency."""
    from scipy.signal import welch
    fs, n = 1000.0, 10_000
    x = np.random.default_rng(3).standard_normal(n)
    x[:2000] *= np.linspace(0.0, 1.0, 2000)
    f, S = cross_spectra([x, -3.0 * x], fs, 4.0)
    df = f[1] - f[0]
    assert df == pytest.approx(0.25)
    assert np.sum(S[0][0]) * df == pytest.approx(np.var(x), rel=1e-9)
    fw, pw = welch(x, fs=fs, nperseg=4000, noverlap=3000)
    assert np.sum(pw) * df > 1.05 * np.var(x)  # what the padding corrects
    band = f > 0
    assert np.allclose(np.abs(S[0][1][band]) / S[0][0][band], 3.0, rtol=1e-9)
    coh = np.abs(S[0][1][band]) ** 2 / (S[0][0][band] * S[1][1][band])
    assert np.allclose(coh, 1.0, rtol=1e-9)


# ---- design_detail physics ----------------------------------------------------------------

def _spec(duration=20.0, **kw):
    return design_eval.EvalSpec(isolator="Damped", roads=("gravel",), duration=duration,
                                backend="linear", **kw)


def _heave(design):
    from orchestrator.cosim.scenario import prepare
    _, params = prepare(_spec().scenario("gravel", design), check_step=False)
    h = screen.deck_heave(params, "Damped")
    return h["natural_frequency_hz"], h["damping_ratio"]


def test_floor_psd_integrates_to_the_floor_rms():
    d = design_figures.design_detail("Damped", {}, {}, roads=("gravel",), duration=10.0,
                                     backend="linear", bump=False)
    r = d["roads"]["gravel"]
    f = np.array(r["f"])
    assert f[0] == pytest.approx(0.25) and f[-1] == pytest.approx(80.0)
    assert np.allclose(np.diff(f), 0.25)
    floor = design_eval.drive(_spec(10.0), "gravel", {}).get("Vehicle.floor_az")
    rms = float(np.sqrt(np.mean(floor ** 2)))
    assert math.sqrt(np.sum(r["psd_floor"]) * 0.25) == pytest.approx(rms, rel=0.02)
    assert d["backend"] == "linear" and d["bump"] is None
    assert d["patient_mass_kg"] == 75.0 and r["speed_kmh"] == 40.0
    json.dumps(d, allow_nan=True)  # plain data: the lead stores it in study.json


@pytest.mark.slow
def test_fmu_backend_detail_agrees_with_the_monolithic_reference(fmu_paths):
    """The FMU chain and the monolithic ODE of the same design give the same spectra and
    bump stroke (the co-simulation's coupling error is well under 1 % at the 1 ms step)."""
    kw = dict(roads=("gravel",), duration=10.0, bump=True, bump_duration=3.0)
    fmu = design_figures.design_detail("Damped", {}, {}, backend="fmu", **kw)
    mono = design_figures.design_detail("Damped", {}, {}, backend="monolithic", **kw)
    assert fmu["backend"] == "fmu"
    for key in ("psd_floor", "psd_deck", "psd_pelvis"):
        assert np.sum(fmu["roads"]["gravel"][key]) == pytest.approx(
            np.sum(mono["roads"]["gravel"][key]), rel=0.01), key
    peak = [np.max(np.abs(d["bump"]["stroke_mm"])) for d in (fmu, mono)]
    assert peak[0] == pytest.approx(peak[1], rel=0.02)


def _peak(r, lo=0.4, hi=4.0):
    f = np.array(r["f"])
    T = np.array(r["transmissibility_deck"])
    ok = (f > lo) & (f < hi) & (np.array(r["coherence_deck"]) >= 0.5)
    i = int(np.argmax(np.where(ok, T, 0.0)))
    return f, T, f[i]


def test_damped_default_transmissibility_follows_the_deck_heave_mode():
    """ζ = 1.16 (the thesis's C on the whole support): the 1-DOF base-excitation peak is not at
    f_n but at f_n·√(√(1 + 8ζ²) − 1)/(2ζ) = 0.67 f_n, and |T| at 0.5 Hz is the closed form's
    1.07, not 1 (a heavily damped mount amplifies below its peak)."""
    d = design_figures.design_detail("Damped", {}, {}, roads=("gravel",), duration=20.0,
                                     backend="linear", bump=False)
    fn, zeta = _heave({})
    assert zeta > 1.0
    f, T, fp = _peak(d["roads"]["gravel"])
    low = (f >= 0.5) & (f <= 0.75)
    assert np.mean(T[low]) == pytest.approx(np.mean(base_excited(f[low], fn, zeta)), rel=0.08)
    assert abs(np.mean(T[low]) - 1.0) < 0.15
    peak = fn * math.sqrt(math.sqrt(1 + 8 * zeta ** 2) - 1) / (2 * zeta)
    assert fp == pytest.approx(peak, rel=0.10)


def test_lightly_damped_peak_at_the_deck_heave_frequency():
    design = {"Isolator.cz": 100.0}
    d = design_figures.design_detail("Damped", design, {}, roads=("gravel",), duration=20.0,
                                     backend="linear", bump=False)
    fn, zeta = _heave(design)
    assert zeta < 0.25
    f, T, fp = _peak(d["roads"]["gravel"])
    assert fp == pytest.approx(fn, rel=0.10)
    assert T[f == fp][0] > 1.8  # a resonance, not the damped default's 1.1


def test_bump_stroke_trace_peaks_at_the_scored_stroke():
    d = design_figures.design_detail("Damped", {}, {}, roads=(), backend="linear",
                                     bump=True, bump_duration=5.0)
    b = d["bump"]
    spec = _spec(bump=True)
    drive = design_eval.drive(spec, "bump", {}, duration=5.0)
    _, clearance = design_eval.static_state(spec, {})
    scored = design_eval.bump_metrics(drive, clearance * 1e-3)["stroke_mm"]
    stroke = np.array(b["stroke_mm"])
    assert np.max(np.abs(stroke)) == pytest.approx(scored, rel=1e-9)
    assert len(b["t"]) <= design_figures.BUMP_POINTS and len(drive.t) > 2 * len(b["t"])
    assert np.all(np.diff(b["t"]) > 0)
    assert b["clearance_mm"] == pytest.approx(20.0)
    # the floor's peak survives the decimation as well
    peak_floor = np.max(np.abs(drive.get("Vehicle.floor_az")))
    assert np.max(np.abs(b["floor_az"])) == pytest.approx(peak_floor, rel=1e-12)
    assert b["height_mm"] == pytest.approx(50.0)


def test_a_refused_design_gives_one_line_errors():
    d = design_figures.design_detail("Damped", {"Isolator.kz": -5.0}, {}, duration=5.0,
                                     backend="linear")
    for part in (d["roads"]["gravel"], d["roads"]["asphalt"], d["bump"]):
        assert set(part) == {"error"} and "\n" not in part["error"] and "kz" in part["error"]


# ---- figures from synthetic input -----------------------------------------------------------

def _synthetic_detail(scale, mass=110.0, failed_road=None):
    f = np.arange(1, 321) * 0.25
    fn = 1.5
    T = base_excited(f, fn, 0.3) * scale
    floor = 0.1 / (1 + (f / 5.0) ** 4)
    road = {"f": list(f), "psd_floor": list(floor), "psd_deck": list(floor * T ** 2),
            "psd_pelvis": list(floor * (0.8 * T) ** 2), "transmissibility_deck": list(T),
            "transmissibility_pelvis": list(0.8 * T),
            "coherence_deck": [0.2 if 10 < x < 12 else 0.95 for x in f],
            "coherence_pelvis": [0.95] * len(f), "speed_kmh": 40.0}
    roads = {"gravel": road, "asphalt": dict(road, speed_kmh=60.0)}
    if failed_road:
        roads[failed_road] = {"error": "DivergenceError: Occupant.deck_az is non-finite"}
    t = np.linspace(0, 5, 1500)
    pulse = np.exp(-((t - 1.0) / 0.05) ** 2)
    bump = {"t": list(t), "floor_az": list(9 * pulse), "deck_az": list(4 * scale * pulse),
            "pelvis_az": list(3 * scale * pulse), "stroke_mm": list(-12 * scale * pulse),
            "clearance_mm": 20.0, "height_mm": 50.0, "length_m": 0.5, "speed_kmh": 40.0}
    return {"variant": "Damped", "design": {}, "overrides": {"Occupant.patient_mass": mass},
            "backend": "linear", "patient_mass_kg": mass, "roads": roads, "bump": bump}


def _png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def _legend_texts(fig):
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


@pytest.mark.slow
def test_transmissibility_and_psd_figures_from_synthetic_details(tmp_path):
    details = [_synthetic_detail(1.0), _synthetic_detail(0.5, failed_road="gravel")]
    labels = ["passive", "semi-active"]
    fig = design_figures.transmissibility_fig(details, labels, "gravel")
    axes = fig.axes
    assert len(axes) == 2
    assert [a.get_xscale() for a in axes] == ["log", "log"]
    assert axes[0].get_xlim() == pytest.approx((0.5, 80.0))
    assert "|H1|" in axes[0].get_ylabel() and "frequency (Hz)" in axes[0].get_xlabel()
    texts = _legend_texts(fig)
    assert any("semi-active: gravel failed (DivergenceError" in t for t in texts)
    assert any("no isolation" in t for t in texts)
    title = fig._suptitle.get_text()
    assert "gravel at 40 km/h" in title and "110 kg" in title and "γ² < 0.5" in title
    # masked where γ² < 0.5: the passive deck curve has no point between 10 and 12 Hz
    x, y = axes[0].lines[0].get_data()
    assert np.all(np.isnan(np.asarray(y)[(np.asarray(x) > 10.1) & (np.asarray(x) < 11.9)]))
    assert np.isfinite(np.asarray(y)[np.asarray(x) == 5.0]).all()

    fig = design_figures.psd_fig(details, labels, "asphalt")
    assert len(fig.axes) == 2
    assert "asphalt at 60 km/h" in fig._suptitle.get_text()
    assert [a.get_title() for a in fig.axes] == ["deck", "pelvis"]
    assert fig.axes[0].lines[0].get_color() == "k"  # the floor as reference
    assert any("floor" in t for t in _legend_texts(fig))
    for name, func in (("t.png", design_figures.transmissibility_figure),
                       ("p.png", design_figures.psd_figure)):
        out = func(details, labels, tmp_path / name)
        _png(out)


@pytest.mark.slow
def test_bump_figure_from_synthetic_details(tmp_path):
    failed = _synthetic_detail(1.0)
    failed["bump"] = {"error": "DivergenceError: bump diverged"}
    details = [_synthetic_detail(1.0, mass=50.0), _synthetic_detail(0.5), failed]
    fig = design_figures.bump_fig(details, ["a", "b", "c"])
    assert len(fig.axes) == 3
    labels = [a.get_ylabel() for a in fig.axes]
    assert "deck" in labels[0] and "pelvis" in labels[1] and "stroke" in labels[2]
    assert all("m/s²" in lab for lab in labels[:2]) and "(mm)" in labels[2]
    clear = sorted(line.get_ydata()[0] for line in fig.axes[2].lines[-2:])
    assert clear == [-20.0, 20.0]
    texts = _legend_texts(fig)
    assert any("c (110 kg): bump failed" in t for t in texts)  # masses differ: named per curve
    assert any("a (50 kg): peak deck 4.0" in t and "stroke 12.0 mm" in t for t in texts)
    lo, hi = fig.axes[2].get_xlim()
    assert 0.5 < lo < 1.0 and 1.0 < hi < 2.0  # the event, not the quiet 5 s
    _png(design_figures.bump_figure(details, ["a", "b", "c"], tmp_path / "b.png"))


@pytest.mark.slow
def test_front_figure_from_synthetic_points(tmp_path):
    rng = np.random.default_rng(0)
    pts = []
    for c, base in (("passive", 0.0), ("semi-active", 15.0)):
        for i in range(30):
            s = float(rng.uniform(5, 120))
            pts.append({"class": c, "variant": "Damped", "label": f"{c} {i}",
                        "worst_eta": base + 20 * (1 - math.exp(-s / 40)), "static_mm": s,
                        "power_w": 0.0 if c == "passive" else float(rng.uniform(1, 50)),
                        "recommended": False})
    feasible = [p for p in pts if p["static_mm"] <= 30]
    best = {c: max((p for p in feasible if p["class"] == c), key=lambda p: p["worst_eta"])
            for c in ("passive", "semi-active")}
    for p in best.values():
        p["recommended"] = True
    pts += [{"class": "passive", "worst_eta": math.nan, "static_mm": 10.0, "power_w": 0.0},
            {"class": "semi-active", "worst_eta": None, "static_mm": 10.0, "power_w": 3.0},
            {"class": "active", "variant": "Active", "label": "too soft", "worst_eta": 60.0,
             "static_mm": 80.0, "power_w": 200.0, "recommended": False}]
    fig = design_figures.front_fig(pts)
    ax_s, ax_0, ax_p = fig.axes
    assert "static deflection" in ax_s.get_xlabel() and "(mm)" in ax_s.get_xlabel()
    assert "η (%)" in ax_s.get_ylabel()
    assert ax_p.get_xscale() == "log" and "(W" in ax_p.get_xlabel()
    assert [t.get_text() for t in ax_0.get_xticklabels()] == ["0 W"]
    texts = _legend_texts(fig)
    top = best["passive"]["worst_eta"]
    assert any(t.startswith("passive: 30 designs") and f"{top:.1f} %" in t
               and f"{30 - top:.1f} points short of 30 %" in t for t in texts)
    assert any(t.startswith("active: 1 design, no design within 30 mm") for t in texts)
    assert any("45 % semi-active target" in t for t in texts)
    # the upper envelope of the passive class never decreases and ends at its best η
    env = ax_s.lines[0].get_ydata()
    assert np.all(np.diff(env) >= 0) and env[-1] == pytest.approx(
        max(p["worst_eta"] for p in pts[:30]))
    # both targets and the limit drawn where an engineer reads them
    assert {30.0, 45.0} <= {line.get_ydata()[0] for line in ax_s.lines
                            if len(set(line.get_ydata())) == 1}
    assert 30.0 in {line.get_xdata()[0] for line in ax_s.lines if len(set(line.get_xdata())) == 1}
    # the recommended semi-active design marked on the power axis, the passive one at 0 W
    stars = [c.get_offsets() for c in ax_p.collections if c.get_sizes()[0] > 200]
    assert len(stars) == 1 and stars[0][0][0] == pytest.approx(best["semi-active"]["power_w"])
    assert [c for c in ax_0.collections if c.get_sizes()[0] > 200]
    _png(design_figures.front_figure(pts, tmp_path / "front.png"))
