"""The paper's figures: the fixed title height of the 2-D panels draws the same pixels as
matplotlib's automatic title placement (which it skips)."""

from __future__ import annotations

import io

import numpy as np
import pytest

from wdcmm_qp import CircleTask, VTask, simulate
from wdcmm_qp.paper import figures


@pytest.fixture(scope="module")
def runs(robot, kin):
    return {name: simulate(robot, form, task, kinematics=kin, compiled=True)
            for name, form, task in (("c1", "scheme1", CircleTask(duration=3.0)),
                                     ("c2", "wdcmm", CircleTask(duration=3.0)),
                                     ("v2", "wdcmm", VTask(duration=2.0)))}


def _pixels(draw, monkeypatch, title_y) -> np.ndarray:
    from matplotlib.image import imread

    monkeypatch.setattr(figures, "TITLE_Y", title_y)
    buf = {}

    def save(fig, path):
        b = io.BytesIO()
        fig.savefig(b, format="png", dpi=100)
        buf["png"] = b.getvalue()
        return path

    monkeypatch.setattr(figures, "_save", save)
    draw()
    return imread(io.BytesIO(buf["png"]))


@pytest.mark.parametrize("which", ["fig3", "fig5", "error"])
def test_fixed_title_height_draws_what_automatic_placement_draws(runs, kin, monkeypatch, which, tmp_path):
    draw = {"fig3": lambda: figures.figure_3(runs["c1"], runs["c2"], tmp_path / "f.png"),
            "fig5": lambda: figures.figure_5(kin, runs["v2"], "Scheme 2", tmp_path / "f.png"),
            "error": lambda: figures.figure_circle_error(runs["c1"], runs["c2"], tmp_path / "f.png")}[which]
    fixed = _pixels(draw, monkeypatch, figures.TITLE_Y)
    auto = _pixels(draw, monkeypatch, None)
    assert fixed.shape == auto.shape and fixed.std() > 0.05
    assert np.array_equal(fixed, auto)
