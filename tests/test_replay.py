"""The replay (wdcmm_qp.replay, ``wdcmm-qp animate``): geometry against hand-written formulas, the page's
content, the GIF and MP4, and bad input refused before anything is written."""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp import CircleTask, Kinematics, load_robot, simulate
from wdcmm_qp.cli import main
from wdcmm_qp.errors import ConfigError, ModelError, OutputError
from wdcmm_qp.replay import build_scene, load_run, robot_of_run, write_replay
from wdcmm_qp.replay.html import build_figure
from wdcmm_qp.replay.scene import pick
from wdcmm_qp.result import SimulationResult


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics(load_robot("wmsdm"))


@pytest.fixture(scope="module")
def run(kin: Kinematics) -> SimulationResult:
    # a short circle: 41 recorded steps, the platform turning and the arm moving
    return simulate(kin.robot, "wdcmm", CircleTask(duration=2.0, radius=0.3), dt=0.05, kinematics=kin)


@pytest.fixture()
def saved(run: SimulationResult, tmp_path: Path) -> Path:
    npz, _ = run.save(tmp_path / "runs", "short")
    return npz


def _files(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


# -- geometry ------------------------------------------------------------------------------------

def test_pick_spreads_instants_evenly_with_both_ends() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    idx = pick(t, 11)
    assert idx.tolist() == list(range(0, 1001, 100))
    assert pick(t, 5000).tolist() == list(range(1001))  # never more instants than steps
    uneven = np.r_[0.0, 0.1, 0.2, 5.0, 9.9, 10.0]
    got = pick(uneven, 3)
    assert got[0] == 0 and got[-1] == 5 and np.all(np.diff(got) > 0)


def test_arm_ends_at_the_recorded_end_effector_and_starts_at_c(run: SimulationResult, kin: Kinematics) -> None:
    s = build_scene(run, kin, max_frames=9)
    assert s.n_frames == 9 and s.index[0] == 0 and s.index[-1] == len(run.t) - 1
    np.testing.assert_allclose(s.arm[:, -1], run.r[s.index], atol=1e-12)  # g(p) as the run recorded it
    np.testing.assert_allclose(s.arm[:, 0, :2], run.pose[s.index, :2], atol=1e-12)
    np.testing.assert_allclose(s.arm[:, 0, 2], 0.0, atol=1e-12)
    # one point per joint of the chain (fixed ones included), plus C
    assert s.arm.shape[1] == len(kin.robot.chain) + 1


def test_platform_outline_follows_the_pose_by_hand(run: SimulationResult, kin: Kinematics) -> None:
    pl = kin.robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    s = build_scene(run, kin, max_frames=5)
    for k, i in enumerate(s.index):
        x, y, phi = run.pose[i]
        fwd, left = np.array([math.cos(phi), math.sin(phi), 0]), np.array([-math.sin(phi), math.cos(phi), 0])
        axle = np.array([x, y, 0]) - d * fwd
        np.testing.assert_allclose(s.heading[k, 0], [x, y, 0], atol=1e-12)
        np.testing.assert_allclose(s.heading[k, 1] - s.heading[k, 0], b * fwd, atol=1e-12)
        corners = s.body[k, :4] - axle
        np.testing.assert_allclose(sorted(np.round(corners @ left, 12)), [-b, -b, b, b], atol=1e-12)
        along = sorted([min(0, d) - r] * 2 + [max(0, d) + r] * 2)
        np.testing.assert_allclose(sorted(np.round(corners @ fwd, 12)), along, atol=1e-12)
        np.testing.assert_array_equal(s.body[k, 0], s.body[k, 4])  # closed
        w = s.wheels[k]
        one = w[: np.flatnonzero(np.isnan(w[:, 0]))[0]]  # the first wheel circle
        centre = axle - b * left + [0, 0, r]
        np.testing.assert_allclose(np.linalg.norm(one - centre, axis=1), r, atol=1e-12)
        np.testing.assert_allclose((one - centre) @ left, 0.0, atol=1e-12)  # upright, in the wheel's plane


def test_bounds_hold_everything_drawn(run: SimulationResult, kin: Kinematics) -> None:
    s = build_scene(run, kin, max_frames=7)
    pts = np.concatenate([s.arm.reshape(-1, 3), s.desired, s.actual, s.body.reshape(-1, 3)])
    assert np.all(pts >= s.bounds[0] - 1e-12) and np.all(pts <= s.bounds[1] + 1e-12)


@pytest.mark.parametrize("bad", [1, 0, 2.5, True, "10"])
def test_scene_refuses_a_bad_frame_count(run: SimulationResult, kin: Kinematics, bad: object) -> None:
    with pytest.raises(ConfigError, match="max_frames"):
        build_scene(run, kin, max_frames=bad)  # type: ignore[arg-type]


# -- the page ------------------------------------------------------------------------------------

def test_figure_has_one_frame_per_instant_with_the_arm_of_that_instant(run: SimulationResult,
                                                                         kin: Kinematics) -> None:
    s = build_scene(run, kin, max_frames=6)
    doc = build_figure(s)
    assert len(doc["frames"]) == 6 and len(doc["layout"]["sliders"][0]["steps"]) == 6
    names = [tr.get("name") for tr in doc["data"]]
    arm = names.index("arm links")
    for k, fr in enumerate(doc["frames"]):
        assert arm in fr["traces"]
        tr = fr["data"][fr["traces"].index(arm)]
        np.testing.assert_allclose(np.c_[tr["x"], tr["y"], tr["z"]], s.arm[k], atol=5e-5)  # 4 decimals [m]
    buttons = [b["label"] for b in doc["layout"]["updatemenus"][0]["buttons"]]
    assert buttons == ["play", "pause"]
    colours = doc["data"][names.index("actual path r (colour: w_arm)")]["line"]["color"]
    np.testing.assert_allclose(colours, s.w_arm, rtol=1e-4)  # w_arm as the path's colour


def test_page_is_self_contained(saved: Path) -> None:
    assert main(["animate", str(saved)]) == 0
    page = saved.with_suffix(".html").read_text()
    assert "<script" in page and "Plotly.newPlot" in page
    tags = re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", page)
    assert tags and not [t for t in tags if re.search(r"\b(?:src|href)\s*=", t)], tags  # nothing loaded from outside
    assert "plotly.js v" in page  # the library itself is embedded


# -- GIF and MP4 ---------------------------------------------------------------------------------

def test_gif_has_the_asked_number_of_frames(saved: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from PIL import Image

    out = tmp_path / "replay.gif"
    assert main(["animate", str(saved), "--out", str(out), "--frames", "4"]) == 0
    assert "animate: 4frame" in capsys.readouterr().err.replace(" ", "").replace("animate:", "animate: ")  # progress
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 4 and im.size == (768, 432)
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(3)
        last = np.asarray(im.convert("RGB"))
    assert (first != last).any()  # the platform and arm moved


def test_mp4_through_ffmpeg(saved: Path, tmp_path: Path) -> None:
    ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the MP4 replay needs imageio-ffmpeg (test extra)")
    out = tmp_path / "replay.mp4"
    assert main(["animate", str(saved), "--out", str(out), "--frames", "6"]) == 0
    assert out.read_bytes()[4:8] == b"ftyp"
    frames, _secs = ffmpeg.count_frames_and_secs(str(out))
    assert frames == 6


def test_mp4_without_ffmpeg_is_a_typed_error_and_writes_nothing(saved: Path, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    import shutil

    monkeypatch.setattr(shutil, "which", lambda _name: None)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    out = tmp_path / "new" / "replay.mp4"
    with pytest.raises(OutputError, match="ffmpeg"):
        write_replay(load_run(saved), out)
    assert not out.parent.exists()


# -- the run's robot -----------------------------------------------------------------------------

def test_robot_is_rebuilt_from_the_run(run: SimulationResult, kin: Kinematics) -> None:
    rob = robot_of_run(run)
    assert rob.chain == kin.robot.chain and rob.platform == kin.robot.platform
    moved = SimulationResult(**{**vars(run), "params": {**run.params, "robot": {**run.params["robot"],
                                                                                 "urdf": "/nonexistent/arm.urdf"}}})
    assert robot_of_run(moved).chain == kin.robot.chain  # the shipped robot of that name
    bare = SimulationResult(**{**vars(run), "params": {}})
    assert robot_of_run(bare, "wmsdm").name == "wmsdm"
    with pytest.raises(ModelError, match="7 arm joints, the run has 6"):
        robot_of_run(bare, "iiwa7_like")


# -- bad input: exit 2, one line, nothing written --------------------------------------------------

def _bad(tmp_path: Path, saved: Path) -> list[tuple[list[str], str]]:
    text = tmp_path / "inputs" / "notes.npz"
    text.write_text("not an archive")
    empty = tmp_path / "inputs" / "other.npz"
    np.savez(empty, a=np.zeros(3))
    foreign = tmp_path / "inputs" / "theirs.html"
    foreign.write_text("someone else's page")
    blocker = tmp_path / "inputs" / "file"
    blocker.write_text("x")
    return [
        (["animate", str(tmp_path / "inputs" / "missing.npz")], "does not exist"),
        (["animate", str(text)], "not a readable .npz"),
        (["animate", str(empty)], "not a wdcmm-qp run"),
        (["animate", str(saved.with_suffix(".json"))], "not a .npz"),
        (["animate", str(saved), "--out", str(tmp_path / "out" / "replay.png")], "must end with one of"),
        (["animate", str(saved), "--out", str(blocker / "replay.html")], "cannot be written"),
        (["animate", str(saved), "--out", str(foreign)], "not written by wdcmm-qp"),
        (["animate", str(saved), "--out", str(tmp_path / "out" / "r.gif"), "--frames", "1"], "--frames"),
    ]


def test_bad_input_is_one_line_exit_2_and_writes_nothing(saved: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "inputs").mkdir()
    cases = _bad(tmp_path, saved)
    for argv, message in cases:
        before = _files(tmp_path)
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2, (argv, err)
        assert err.count("\n") == 1 and message in err and "Traceback" not in err, (argv, err)
        assert _files(tmp_path) == before, argv
    assert (tmp_path / "inputs" / "theirs.html").read_text() == "someone else's page"


def test_a_run_without_its_json_uses_the_robot_option(saved: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    saved.with_suffix(".json").unlink()
    assert main(["animate", str(saved), "--robot", "iiwa7_like"]) == 2
    err = capsys.readouterr().err
    assert "7 arm joints, the run has 6" in err and not saved.with_suffix(".html").exists()
    assert main(["animate", str(saved), "--frames", "3"]) == 0  # default: wmsdm, which fits
    assert "Plotly.newPlot" in saved.with_suffix(".html").read_text()


# -- reproduce -----------------------------------------------------------------------------------

def test_reproduce_writes_the_replay_of_each_run(tmp_path: Path) -> None:
    from wdcmm_qp.paper import RUNS, reproduce

    rep = reproduce(tmp_path / "with", dt=0.25, figures=False, workers=1, compare=())
    for spec in RUNS:
        page = tmp_path / "with" / f"{spec.name}.html"
        assert rep.paths[f"{spec.name}.html"] == page and page.is_file()
        assert f"{spec.name} | wmsdm" in page.read_text()  # the run's own title
        assert rep.timings[f"replay:{spec.name}"] > 0
    assert not list((tmp_path / "with" / "readings").rglob("*.html"))  # the compared readings: runs only
    rep = reproduce(tmp_path / "without", dt=0.25, figures=False, workers=1, compare=(), replays=False)
    assert not list((tmp_path / "without").glob("*.html")) and not any(k.endswith(".html") for k in rep.paths)
