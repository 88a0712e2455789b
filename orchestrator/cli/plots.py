"""Plots of runs and comparisons (matplotlib imported inside each function, drawn by Agg
without pyplot: figstyle.figure).

Each ``*_figure`` function returns the Figure (tests read its axes); the writer beside it
saves it. Every plot answers one question at a glance: curves differ in style as
well as colour, reference lines are in the legend, axis limits follow the content and log
axes carry 1-2-5 labels where they span less than three decades.

What a figure cannot show at its resolution is not drawn: a curve over a whole drive keeps,
per pixel column, its smallest and largest sample (`min_max_columns`), so every peak stays
where it was. The spectra and the causal weighting are computed with numpy alone (importing
scipy.signal costs more than both plots of a run).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from stretcher_fmi.comfort.spectra import fast_length

from ..studies.figstyle import (  # noqa: F401  (re-exported: the commands draw with them)
    MARKERS, PSD_EDGE_DB, PSD_RANGE, STYLES, WK_BAND, WK_SENSITIVE, content_edge, figure,
    log_ticks, margins, psd_axes)

ROUND_OFF_PSD = 1e-20        # (m/s²)²/Hz: below this a PSD is round-off, not motion
WINDOW_S = 5.0               # readable time window of the time histories
TAU_S = 1.0                  # running r.m.s. integration time (ISO 2631-1 6.3.1)
DPI = 110                    # files.write_figure's resolution
# pixel columns a curve over the whole drive gets at most (the 10 in wide run figure has
# about 950 at DPI): two samples per column, its minimum and maximum
COLUMNS = 1000
# the record continued by its first value this long before it is weighted causally: the
# weighting's slowest mode (the 0.4 Hz high-pass, Q = 1/√2) decays e^-35 in that time
CAUSAL_PAD_S = 20.0


def _psd(x, fs):
    """Welch PSD, segments of 8 s (0.125 Hz) but at most a quarter of the record, at least
    2 s: a 10 s run averages seven overlapping segments instead of showing one periodogram.
    scipy.signal.welch's defaults (periodic Hann window, half overlap, each segment's mean
    removed, one-sided density), computed with numpy."""
    x = np.asarray(x, dtype=float)
    seconds = min(8.0, max(2.0, len(x) / fs / 4.0))
    nper = int(min(len(x), max(256, fs * seconds)))
    step = nper - nper // 2
    seg = np.lib.stride_tricks.sliding_window_view(x, nper)[::step]
    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nper) / nper)
    spec = np.fft.rfft((seg - seg.mean(axis=1, keepdims=True)) * win, n=nper, axis=1)
    p = (spec.real ** 2 + spec.imag ** 2).mean(axis=0) / (fs * float(win @ win))
    p[1:nper // 2 + (nper % 2)] *= 2.0  # one-sided: every bin but DC and (even) Nyquist
    return np.fft.rfftfreq(nper, 1.0 / fs), p


def causal_weighting(x, fs: float, weighting: str) -> np.ndarray:
    """x weighted as an instrument filters it, causally and from rest at its first value (no
    wrap-around of the record's end into its start): the analog weighting applied by FFT to
    the record continued by CAUSAL_PAD_S of x[0], into which the circular convolution wraps."""
    from stretcher_fmi.comfort.weighting import apply_weighting
    x = np.asarray(x, dtype=float)
    n = fast_length(len(x) + int(round(CAUSAL_PAD_S * fs)))
    return apply_weighting(np.concatenate([x, np.full(n - len(x), x[0])]), fs, weighting)[:len(x)]


def _summary_aw(result, where: str, axis: str, x, fs: float, weighting: str) -> float:
    """a_w of signal x as the run summary has it (the same column, the same weighting), or
    computed where the summary lacks it."""
    value = result.summary.get(where, {}).get(f"aw_{axis}") if result.summary else None
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    from stretcher_fmi.comfort.metrics import rms
    from stretcher_fmi.comfort.weighting import apply_weighting
    return rms(apply_weighting(x, fs, weighting))


def min_max_columns(t, y, columns: int = COLUMNS):
    """(t, y) cut to the smallest and the largest sample of each of `columns` blocks, in
    their time order: drawn at the figure's resolution, the same curve (every peak kept)
    from two samples per pixel column. A short record is returned as it is."""
    n = len(t)
    k = n // columns
    if k < 3:
        return t, y
    m = n // k * k
    blocks = np.asarray(y[:m]).reshape(-1, k)
    lo, hi = blocks.argmin(axis=1), blocks.argmax(axis=1)
    base = np.arange(len(blocks)) * k
    idx = np.empty(2 * len(blocks) + n - m, dtype=np.intp)
    idx[:2 * len(blocks):2] = base + np.minimum(lo, hi)
    idx[1:2 * len(blocks):2] = base + np.maximum(lo, hi)
    idx[2 * len(blocks):] = np.arange(m, n)
    return t[idx], y[idx]


def _fs(result) -> float:
    t = result.data[:, 0]
    return 1.0 / (t[1] - t[0])


def _number(value) -> float:
    """A summary figure as a float; nan where it is missing or n/a (None)."""
    return float(value) if isinstance(value, (int, float)) else math.nan


def _efficiency_text(s: dict) -> str:
    eff = _number(s.get("isolation_efficiency_pct"))
    return f"{eff:.1f} %" if math.isfinite(eff) else "n/a"


# ---- run ---------------------------------------------------------------------------------

# label, name, colour, line style, width, z-order: the floor thin and on top, the deck thick,
# the pelvis dashed over it (it may follow the deck closely)
VERTICAL = (("Vehicle.floor_az", "floor", "k", "-", 0.9, 3),
            ("Occupant.deck_az", "deck", "tab:blue", "-", 2.0, 2),
            ("Occupant.pelvis_az", "pelvis", "tab:orange", "--", 1.3, 2.5))


def _pelvis_follows_deck(result) -> bool:
    """The pelvis signal within 1 % r.m.s. of the deck's (a rigid patient near the deck's
    centre): its curve then lies on the deck's and its label says so."""
    cols = result.columns
    if "Occupant.pelvis_az" not in cols or "Occupant.deck_az" not in cols:
        return False
    deck = result.column("Occupant.deck_az")
    diff = result.column("Occupant.pelvis_az") - deck
    return float(np.sqrt(np.mean(diff ** 2))) <= 0.01 * float(np.sqrt(np.mean(deck ** 2)))


def _legend_above(ax, ncol: int = 3, room: float = 0.45) -> None:
    """Legend in a band added above the data, so it hides no curve."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + room * (hi - lo))
    ax.legend(loc="upper center", ncol=ncol, fontsize=8, framealpha=0.9)


def worst_window(signal, fs: float, length: float = WINDOW_S) -> tuple[int, int]:
    """Sample range [i0, i1) of the `length` s around the highest 1 s running r.m.s."""
    from stretcher_fmi.comfort.metrics import running_rms
    n = len(signal)
    w = min(n, max(2, int(round(length * fs))))
    peak = int(np.argmax(running_rms(signal, fs, TAU_S)))  # end of the worst second
    i0 = min(max(0, peak - int(round(TAU_S * fs / 2)) - w // 2), n - w)
    return i0, i0 + w


def _envelope(t, lo, hi, blocks: int = 1500):
    """Block minima and maxima: the band a dense signal fills, drawable at any duration."""
    k = max(1, len(t) // blocks)
    m = len(t) // k * k
    if m == 0:
        return t, lo, hi
    return (t[:m].reshape(-1, k)[:, 0], lo[:m].reshape(-1, k).min(axis=1),
            hi[:m].reshape(-1, k).max(axis=1))


def limiter_clearance_mm(system, params: dict) -> float | None:
    """The isolator's limiter clearance (mm) as the run sets it; None without a limiter or
    for an isolator that is not a built-in variant."""
    from ..cosim.components import physics_class
    element = system.elements.get("Isolator")
    cls = physics_class(element.source) if element else None
    if cls is None or "limiter_clearance" not in {s.name for s in cls.parameter_specs()}:
        return None
    p = {s.name: s.default for s in cls.parameter_specs()}
    p.update(params.get("Isolator", {}))
    return 1000.0 * float(p["limiter_clearance"]) if int(p["limiter_enabled"]) else None


def time_histories_figure(result, clearance_mm: float | None = None):
    """Top: 5 s of floor, deck and pelvis acceleration around the deck's worst second.
    Then over the whole drive: the Wk-weighted running r.m.s. (τ = 1 s) of the three (weighted
    causally, as an instrument would: no wrap-around of the record's end into its start,
    `causal_weighting`; the a_w in the legend is the run summary's), the
    band the four mounts' dynamic deflections fill with the limiter stops, and the Wd
    running r.m.s. of the pelvis's horizontal acceleration."""
    from stretcher_fmi.comfort.metrics import running_rms
    from stretcher_fmi.comfort.weighting import apply_weighting
    t = result.data[:, 0]
    fs = _fs(result)
    cols = result.columns
    fig, axes = figure((10, 11), 4, 1, gridspec_kw={"height_ratios": [1.4, 1, 0.8, 0.8]})
    ax_w, ax_r, ax_d, ax_h = axes
    deck = result.column("Occupant.deck_az") if "Occupant.deck_az" in cols else result.data[:, 1]
    i0, i1 = worst_window(apply_weighting(deck, fs, "Wk"), fs)
    sel = slice(i0, i1)
    same = _pelvis_follows_deck(result)
    for label, name, colour, style, lw, z in VERTICAL:
        if label not in cols:
            continue
        x = result.column(label)
        shown = f"{name} (within 1 % of the deck)" if name == "pelvis" and same else name
        ax_w.plot(t[sel], x[sel], color=colour, ls=style, lw=lw, zorder=z, label=shown)
        run = running_rms(causal_weighting(x, fs, "Wk"), fs, TAU_S)
        ax_r.plot(*min_max_columns(t, run), color=colour, ls=style, lw=lw, zorder=z,
                  label=f"{name}: a_w = {_summary_aw(result, name, 'z', x, fs, 'Wk'):.2f}, "
                        f"MTVV = {run.max():.2f} m/s²")
    whole = i0 == 0 and i1 == len(t)
    ax_w.set_xlim(t[i0], t[i1 - 1])
    ax_w.set_ylabel("vertical acc. (m/s²)")
    ax_w.set_xlabel("time (s)")
    ax_w.set_title(f"the whole run ({t[-1] - t[0]:.1f} s)" if whole else
                   f"{t[i1 - 1] - t[i0]:.0f} s around the deck's highest 1 s running r.m.s. "
                   f"(t = {t[i0]:.1f}–{t[i1 - 1]:.1f} s)", fontsize=10)
    _legend_above(ax_w, room=0.3)
    if not whole:
        ax_r.axvspan(t[i0], t[i1 - 1], color="0.9", zorder=0, label="window shown above")
    ax_r.set_ylabel("Wk running r.m.s. (m/s²)")
    ax_r.set_title(f"vertical, whole drive: running r.m.s. of the Wk-weighted acceleration "
                   f"(τ = {TAU_S:g} s, ISO 2631-1 6.3.1)", fontsize=10)
    ax_r.set_ylim(bottom=0.0)
    _legend_above(ax_r, ncol=2, room=0.55)

    defl = [result.column(f"Isolator.defl{i}_z") for i in range(1, 5)
            if f"Isolator.defl{i}_z" in cols]
    if defl:
        d = np.array([(x - x[0]) * 1000.0 for x in defl])
        te, lo, hi = _envelope(t, d.min(axis=0), d.max(axis=0))
        worst = int(np.argmax(np.abs(d).max(axis=1)))
        ax_d.fill_between(te, lo, hi, facecolor="tab:purple", edgecolor="tab:purple",
                          alpha=0.8, lw=0.8, step="post",  # the edge: visible when mounts agree
                          label=f"range of the {len(defl)} mounts (largest "
                                f"{np.abs(d).max():.1f} mm, mount {worst + 1})")
        if clearance_mm:
            for s in (1, -1):
                ax_d.axhline(s * clearance_mm, color="k", ls="--", lw=1,
                             label=f"limiter stops ±{clearance_mm:g} mm" if s > 0 else None)
        _legend_above(ax_d, ncol=2, room=0.3)
    ax_d.set_ylabel("dynamic deflection (mm)")
    ax_d.set_title("mount deflection from static, whole drive", fontsize=10)
    for a, colour, style in (("x", "tab:green", "-"), ("y", "tab:red", "--")):
        label = f"Occupant.pelvis_a{a}"
        if label in cols:
            x = result.column(label)
            ax_h.plot(*min_max_columns(t, running_rms(causal_weighting(x, fs, "Wd"), fs, TAU_S)),
                      color=colour, ls=style, lw=1.2,
                      label=f"pelvis {a}: a_w = {_summary_aw(result, 'pelvis', a, x, fs, 'Wd'):.2f} m/s²")
    ax_h.set_ylim(bottom=0.0)
    ax_h.set_ylabel("Wd running r.m.s. (m/s²)")
    ax_h.set_title("horizontal, whole drive: Wd-weighted running r.m.s. at the pelvis", fontsize=10)
    if ax_h.lines:
        _legend_above(ax_h, ncol=2, room=0.35)
    for ax in (ax_r, ax_d, ax_h):
        ax.set_xlim(t[0], t[-1])
        ax.set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    s = result.summary
    fig.suptitle(f"{s['isolator']} on {s['road']}: isolation efficiency {_efficiency_text(s)}")
    margins(fig, top=0.65, bottom=0.6, right=0.25, hspace=0.42)
    return fig


def time_histories(result, path: Path, clearance_mm: float | None = None):
    from ..files import write_figure
    return write_figure(path, time_histories_figure(result, clearance_mm))


def psd_figure(result):
    """Floor, deck and pelvis vertical PSD over the band the road excites."""
    fs = _fs(result)
    fig, ax = figure((9, 5))
    curves, same = [], _pelvis_follows_deck(result)
    for label, name, colour, style, lw, z in VERTICAL:
        if label not in result.columns:
            continue
        f, p = _psd(result.column(label), fs)
        ax.loglog(f, p, color=colour, ls=style, lw=lw, zorder=z,
                  label=name + (" (within 1 % of the deck)" if same and name == "pelvis" else ""))
        curves.append((f, p))
    psd_axes(ax, curves, curves[0], fs / 2.0)
    ax.legend(fontsize=8, loc="lower left")
    s = result.summary
    quiet = max(float(p.max()) for _, p in curves) < ROUND_OFF_PSD
    ax.set_title(f"{s['isolator']} on {s['road']}: vertical acceleration PSD"
                 + ("\n(round-off level: this road excites nothing)" if quiet else ""))
    margins(fig, top=0.6 if quiet else 0.38, right=0.15)
    return fig


def psd_plot(result, path: Path):
    from ..files import write_figure
    return write_figure(path, psd_figure(result))


# ---- compare -----------------------------------------------------------------------------

def compare_figures(results: dict) -> dict:
    """file name -> Figure: efficiency bars, deck PSD overlay, static deflection vs η."""
    s0 = next(iter(results.values())).summary
    scenario = f"{s0['road']} at {s0['speed_kmh']:g} km/h, {s0['duration_s']:g} s"
    eff = {n: _number(r.summary.get("isolation_efficiency_pct")) for n, r in results.items()}
    contacts = {n: int(r.summary.get("limiter_contacts") or 0) for n, r in results.items()}
    return {"efficiency.png": _efficiency_figure(eff, scenario, contacts),
            "psd_overlay.png": _psd_overlay_figure(results, scenario),
            "deflection_vs_efficiency.png": _deflection_figure(results, eff, scenario)}


def _efficiency_figure(eff: dict, scenario: str, contacts: dict | None = None):
    """Bars of η per variant: green where it meets the target, red where it misses it,
    orange where η is above the target but the deck hit its limiter (not a pass). Long
    variant names are broken at their capitals and slanted, so no two labels touch."""
    from matplotlib.patches import Patch

    from ..studies.thesis import TARGET
    contacts = contacts or {}
    fig, ax = figure((9, 5.2))
    values = list(eff.values())
    kind = ["contacts" if math.isfinite(e) and e >= TARGET and contacts.get(n, 0) else
            "meets" if math.isfinite(e) and e >= TARGET else "misses"
            for n, e in zip(eff, values)]
    look = {"meets": ("tab:green", ""), "misses": ("tab:red", "//"),
            "contacts": ("tab:orange", "xx")}
    x = np.arange(len(values))
    bars = ax.bar(x, [e if math.isfinite(e) else 0.0 for e in values],
                  color=[look[k][0] for k in kind], hatch=[look[k][1] for k in kind],
                  edgecolor="k", lw=0.6)
    ax.bar_label(bars, labels=[f"{e:.1f}" if math.isfinite(e) else "n/a" for e in values],
                 padding=2, fontsize=9)
    ax.set_xticks(x, [_break_name(n) for n in eff], rotation=30, ha="right",
                  rotation_mode="anchor", fontsize=8)
    ax.axhline(TARGET, color="k", ls="--", lw=1.2, label=f"{TARGET:g} % target")
    ax.axhline(0, color="k", lw=0.5)
    handles = [Patch(facecolor="tab:green", edgecolor="k", label="meets the target"),
               Patch(facecolor="tab:red", edgecolor="k", hatch="//", label="misses it")]
    if "contacts" in kind:
        handles.append(Patch(facecolor="tab:orange", edgecolor="k", hatch="xx",
                             label="not a pass: limiter contacts"))
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, fontsize=8, loc="best")
    ax.margins(y=0.12)
    ax.set_ylabel("vertical isolation efficiency (%)")
    ax.set_title(f"Deck vs floor, Wk-weighted: 1 − a_w,deck / a_w,floor ({scenario})", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    margins(fig, bottom=1.0, right=0.15)
    return fig


def _break_name(name: str, width: int = 12) -> str:
    """A CamelCase variant name over two lines at a capital when it is longer than `width`
    ('QuasiZero' over 'Stiffness'); a file name or a short name as it is."""
    import re
    if len(name) <= width:
        return name
    cuts = [m.start() for m in re.finditer(r"(?<=[a-z])(?=[A-Z])", name)]
    if not cuts:
        return name
    cut = min(cuts, key=lambda c: abs(c - len(name) / 2))
    return name[:cut] + "\n" + name[cut:]


def _psd_overlay_figure(results: dict, scenario: str):
    """Floor and every variant's deck PSD. Each deck curve has its own colour, line style and
    marker; a curve that lies on an earlier one (within 1 % r.m.s. in the band shown) is
    drawn as its markers alone over it and its label names the curve it lies on."""
    names = list(results)
    first = results[names[0]]
    fig, ax = figure((9, 5.6))
    fs = _fs(first)
    floor = _psd(first.column("Vehicle.floor_az"), fs)
    ax.loglog(*floor, color="k", lw=2.2, zorder=3, label=f"floor ({names[0]} run)")
    curves, drawn = [floor], []
    for k, n in enumerate(names):
        f, p = _psd(results[n].column("Occupant.deck_az"), _fs(results[n]))
        under = next((m for m, (f2, p2) in drawn if _same_curve(f, p, f2, p2)), None)
        look = {"color": f"C{k % 10}", "marker": MARKERS[k % len(MARKERS)], "ms": 4.5,
                "markevery": (0.02 + 0.013 * k, 0.09), "mec": "k", "mew": 0.4}
        if under is None:
            ax.loglog(f, p, ls=STYLES[k % len(STYLES)], lw=1.3, zorder=2,
                      label=f"deck, {n}", **look)
        else:
            ax.loglog(f, p, ls="none", zorder=4, label=f"deck, {n} (on {under}'s curve)", **look)
        drawn.append((n, (f, p)))
        curves.append((f, p))
    psd_axes(ax, curves, floor, fs / 2.0)
    ax.legend(fontsize=8, loc="lower left", ncol=2)
    ax.set_title(f"Deck vertical acceleration PSD per variant ({scenario})", fontsize=10)
    margins(fig, right=0.15)
    return fig


def _same_curve(f, p, f2, p2, tol: float = 0.01) -> bool:
    """Two PSDs on one frequency grid within `tol` r.m.s. of each other (amplitude) over the
    Wk band: drawn, one would hide the other."""
    if len(f) != len(f2) or not np.allclose(f, f2):
        return False
    band = (f >= WK_BAND[0]) & (f <= WK_BAND[1]) & (p2 > 0)
    if not band.any():
        return False
    return float(np.sqrt(np.mean((np.sqrt(p[band] / p2[band]) - 1.0) ** 2))) <= tol


def _deflection_figure(results: dict, eff: dict, scenario: str):
    from ..studies.thesis import LIMIT_MM, TARGET
    fig, ax = figure((8, 5.5))
    stat = {n: _number(r.summary.get("static_deflection_mm")) for n, r in results.items()}
    for k, n in enumerate(results):
        ax.scatter(stat[n], eff[n], s=60, marker=MARKERS[k % len(MARKERS)], color=f"C{k % 10}",
                   edgecolors="k", zorder=3, label=n)
        ax.annotate(n, (stat[n], eff[n]), textcoords="offset points", xytext=(6, 4), fontsize=8)
    ax.axhline(TARGET, color="k", ls="--", lw=1, label=f"{TARGET:g} % efficiency target")
    ax.axvline(LIMIT_MM, color="0.3", ls=":", lw=1.4,
               label=f"{LIMIT_MM:g} mm static deflection limit")
    # the corner where both are met, kept in view when every variant misses it
    top = max([e for e in eff.values() if math.isfinite(e)] + [TARGET]) + 10.0
    ax.fill_between([0.0, LIMIT_MM], TARGET, top, color="tab:green", alpha=0.12, lw=0,
                    label="both met")
    known = [d for d in stat.values() if math.isfinite(d)] or [0.0]
    x_hi = max(LIMIT_MM * 1.2, max(known) * 1.1)
    ax.set_xlim(min([0.0] + known) - 0.03 * x_hi, x_hi)
    ax.set_xlabel("static deflection under the patient (mm)")
    ax.set_ylabel("vertical isolation efficiency (%)")
    ax.set_title(f"Static deflection vs isolation efficiency ({scenario})", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    margins(fig)
    return fig


def compare_plots(results: dict, out: Path) -> list[Path]:
    from ..files import write_figure
    return [write_figure(out / name, fig) for name, fig in compare_figures(results).items()]
