"""The 1/3-octave figure of `evaluate`: its axes, not only that a file exists."""
import math

import numpy as np
import pytest

from orchestrator.cli.cmd_evaluate import DECADES, third_octave_figure
from stretcher_fmi.comfort import summarize_channel

pytestmark = pytest.mark.slow  # figures; the fast tier is physics and bad input

FS, T = 200.0, 20.0


@pytest.fixture(scope="module")
def result():
    t = np.arange(int(FS * T)) / FS
    tone = 0.8 * np.sin(2 * math.pi * 5 * t) + 0.05 * np.sin(2 * math.pi * 1.6 * t)
    side = 0.3 * np.sin(2 * math.pi * 2 * t)
    ch = {"Occupant.deck_az": summarize_channel(tone, FS, "Wk"),
          "Occupant.pelvis_az": summarize_channel(tone.copy(), FS, "Wk"),
          "Occupant.deck_ax": summarize_channel(side, FS, "Wd"),
          "Occupant.deck_ay": summarize_channel(np.zeros_like(t), FS, "Wd")}
    return {"channels": ch}


def _draw(result):
    fig, notes = third_octave_figure(result, "test")
    fig.canvas.draw()
    return fig, notes


def test_axes_are_set_by_the_content(result):
    fig, notes = _draw(result)
    axes = fig.axes
    assert [ax.get_title(loc="left") for ax in axes] == ["vertical (Wk)", "horizontal (Wd)"]
    assert notes == ["Occupant.deck_ay"]  # all zero: not drawn, named
    for ax in axes:
        lo, hi = ax.get_ylim()
        data = [ln for ln in ax.get_lines() if not ln.get_label().startswith(("0.", "1.", "2 "))]
        top = max(np.max(ln.get_ydata()) for ln in data)
        bottom = min(np.min(ln.get_ydata()) for ln in data)
        assert hi <= 2.0 * max(top, 0.315 / 1.0) * 1.001 and hi >= top
        assert hi / lo <= 10 ** DECADES * 1.001  # no 14 decades of nothing
        # the lowest band is on the axis, or the axis spans its full DECADES; nothing empty below
        assert lo <= bottom or hi / lo == pytest.approx(10 ** DECADES)
        assert lo >= 0.5 * bottom * 0.999
        lx = ax.get_xlim()
        assert 0.4 < lx[0] < 0.5 and 80 < lx[1] < 100


def test_identical_channels_drawn_once_and_every_reference_line_in_the_legend(result):
    fig, _ = _draw(result)
    wk, wd = fig.axes
    labels = [t.get_text() for t in wk.get_legend().get_texts()]
    assert labels[0] == "Occupant.deck_az = pelvis_az"
    assert "Occupant.pelvis_az" not in labels
    boundaries = [lb for lb in labels if "from one band" in lb]
    assert [lb.split()[0] for lb in boundaries] == ["0.315", "0.5", "0.8", "1.25", "2"]
    assert "a little uncomfortable" in boundaries[0]
    assert len(wk.get_lines()) == 1 + 5  # one data line, five boundaries, each labelled
    assert [t.get_text() for t in wd.get_legend().get_texts()][0] == "Occupant.deck_ax"


def test_enough_tick_labels(result):
    fig, _ = _draw(result)
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        shown = [t.get_text() for t in ax.get_yticklabels()
                 if t.get_text() and lo <= t.get_position()[1] <= hi]
        assert len(shown) >= 4, shown
        assert all("10^" not in s and "$" not in s for s in shown)  # plain numbers
    x = [t.get_text() for t in fig.axes[-1].get_xticklabels() if t.get_text()]
    assert x == ["0.5", "1", "2", "5", "10", "20", "50", "80"]
