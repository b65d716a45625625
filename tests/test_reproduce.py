"""End-to-end test of the main job: ``wdcmm-qp reproduce`` (four runs, figures, claims, report)."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp import cli
from wdcmm_qp.errors import ConfigError, OutputError
from wdcmm_qp.paper.claims import claim_ids
from wdcmm_qp.paper.figures import FIGURES
from wdcmm_qp.paper.readings import DEFAULT_READING, READINGS
from wdcmm_qp.paper.reproduce import RUNS, reproduce

STEPS = {"circle": 3001, "v": 2001}  # D / dt + 1 at dt = 0.01 (30 s, 20 s)
ARRAYS = {"t": (), "q": (8,), "pose": (3,), "qdot": (8,), "r": (3,), "r_d": (3,), "w": (), "w_arm": (),
          "compute_time": ()}


@pytest.fixture(scope="module")
def repro(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path, str]:
    out = tmp_path_factory.mktemp("paper")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli.main(["reproduce", "--out", str(out), "--compare", "baseline"])
    return rc, out, buf.getvalue()


@pytest.fixture(scope="module")
def claims_doc(repro: tuple[int, Path, str]) -> dict:
    return json.loads((repro[1] / "claims.json").read_text())


def _claim(doc: dict, cid: str) -> dict:
    return next(c for c in doc["claims"] if c["id"] == cid)


def _load(out: Path, name: str) -> dict[str, np.ndarray]:
    with np.load(out / f"{name}.npz") as z:
        return {k: z[k] for k in z.files}


def test_command_succeeds_and_prints_summary(repro: tuple[int, Path, str]) -> None:
    rc, out, text = repro
    assert rc == 0
    for cid in claim_ids():
        assert cid in text
    assert "claims hold" in text and "wall time" in text


def test_runs_written_with_arrays_and_params(repro: tuple[int, Path, str]) -> None:
    out = repro[1]
    assert len(RUNS) == 4
    for spec in RUNS:
        arr = _load(out, spec.name)
        n = STEPS[spec.task]
        for key, tail in ARRAYS.items():
            assert arr[key].shape == (n, *tail), (spec.name, key)
            assert np.all(np.isfinite(arr[key]))
        assert arr["t"][0] == 0 and math.isclose(arr["t"][-1], (n - 1) * 0.01)
        doc = json.loads((out / f"{spec.name}.json").read_text())
        assert doc["params"]["formulation"]["name"] == spec.formulation
        assert doc["params"]["task"]["name"] == spec.task
        assert doc["params"]["dt_s"] == 0.01 and doc["params"]["integrator"] == "rk4"
        assert doc["metrics"]["complete"] is True
    eta = {s.name: json.loads((out / f"{s.name}.json").read_text())["params"]["formulation"]["eta"] for s in RUNS}
    assert eta == {"circle_scheme1": 0.0, "circle_scheme2": 0.01, "v_scheme2": 0.01, "v_scheme1": 0.0}


def test_figures_exist_and_are_not_blank(repro: tuple[int, Path, str]) -> None:
    from matplotlib.image import imread

    out = repro[1]
    assert len(FIGURES) == 6
    for f in FIGURES:
        p = out / f"{f.name}.png"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
        assert p.stat().st_size > 15_000, p
        img = imread(p)
        assert img.shape[0] >= 400 and img.shape[1] >= 700
        rgb = img[..., :3]
        assert rgb.std() > 0.05  # drawn, not a blank canvas
        assert (rgb.min(axis=2) < 0.5).mean() > 0.01  # some dark ink (lines, text)


def test_claims_json_structure(claims_doc: dict) -> None:
    doc = claims_doc
    assert {"version", "params", "wall_time_s", "criteria", "summary", "claims"} <= set(doc)
    ids = [c["id"] for c in doc["claims"]]
    assert ids == claim_ids() and len(set(ids)) == len(ids) >= 15
    for c in doc["claims"]:
        assert {"id", "section", "text", "criterion", "paper_value", "measured_value", "holds", "reason", "runs",
                "measured"} <= set(c)
        assert isinstance(c["holds"], bool)
        assert c["text"] and c["criterion"] and c["paper_value"] and c["measured_value"] != "not measured"
        assert c["measured"], c["id"]
        assert bool(c["reason"]) == (not c["holds"]), c["id"]  # a reason exactly where it does not hold
    n = sum(c["holds"] for c in doc["claims"])
    assert doc["summary"] == {"total": len(ids), "holds": n, "does_not_hold": len(ids) - n}
    assert doc["params"]["dt_s"] == 0.01 and doc["wall_time_s"] > 0


def test_report_mentions_every_claim_and_figure(repro: tuple[int, Path, str], claims_doc: dict) -> None:
    out = repro[1]
    text = (out / "report.md").read_text()
    for c in claims_doc["claims"]:
        assert f"`{c['id']}`" in text
    for f in FIGURES:
        assert f"({f.name}.png)" in text
    assert "Wall time" in text and "dt = 0.01 s" in text
    for c in claims_doc["claims"]:
        if not c["holds"]:
            assert c["reason"][1:40] in text  # the report capitalises it


def test_claims_agree_with_the_arrays(repro: tuple[int, Path, str], claims_doc: dict) -> None:
    """A few claims recomputed here from the npz files, independently of wdcmm_qp.paper.claims."""
    out = repro[1]
    c2 = _load(out, "circle_scheme2")
    err = np.linalg.norm(c2["r_d"] - c2["r"], axis=1).max()
    c = _claim(claims_doc, "circle.s2.max_error")
    assert c["measured"]["max_position_error_m"] == pytest.approx(err, rel=1e-12)
    assert c["holds"] == bool(err < 2.5e-6)

    thd2 = np.abs(c2["qdot"][:, 2:]).max()
    c = _claim(claims_doc, "circle.s2.max_theta_dot")
    assert c["measured"]["max_abs_theta_dot_rad_s"] == pytest.approx(thd2, rel=1e-12)
    assert c["holds"] == bool(thd2 < 0.2)

    c1 = _load(out, "circle_scheme1")
    thd1 = np.abs(c1["qdot"][:, 2:]).max()
    c = _claim(claims_doc, "circle.s1.max_theta_dot")
    assert c["measured"]["max_abs_theta_dot_rad_s"] == pytest.approx(thd1, rel=1e-12)
    assert c["holds"] == bool(thd1 > 1.5)
    c = _claim(claims_doc, "circle.s2.much_smaller_than_s1")
    assert c["holds"] == bool(thd2 <= 0.5 * thd1)

    v2 = _load(out, "v_scheme2")
    e = np.linalg.norm(v2["r_d"] - v2["r"], axis=1)
    t_max = v2["t"][int(np.argmax(e))]
    c = _claim(claims_doc, "v.s2.error_at_turn")
    assert c["measured"]["time_of_max_position_error_s"] == pytest.approx(t_max)
    assert c["holds"] == bool(abs(t_max - 10.0) <= 1.0)
    c = _claim(claims_doc, "v.s2.max_error")
    assert c["holds"] == bool(e.max() < 2.5e-5)

    # Links 2-6 in line ~ theta_3 and theta_5 within 10 deg of 0 mod pi for this arm (claims.py
    # measures the angle between the links' lines instead; the two differ by a step or so).
    def in_line(q: np.ndarray) -> np.ndarray:
        near = lambda a: np.abs((a + np.pi / 2) % np.pi - np.pi / 2) < np.deg2rad(10.0)  # noqa: E731
        return near(q[:, 2 + 2]) & near(q[:, 2 + 4])

    for name, cid in (("circle_scheme1", "circle.s1.links_in_line"),):
        frac = in_line(_load(out, name)["q"])[:-1].mean()
        c = _claim(claims_doc, cid)
        assert c["measured"]["fraction_links_in_line"] == pytest.approx(frac, abs=0.01)
        assert c["holds"] == bool(frac > 0.5)
    assert not in_line(c2["q"]).any() and not in_line(v2["q"]).any()

    w, wa = v2["w"], v2["w_arm"]
    c = _claim(claims_doc, "v.s2.manipulability_increasing")
    assert c["holds"] == bool(w[-1] > w[0] and wa[-1] > wa[0] and np.all(np.diff(w) >= -0.01 * (w[-1] - w[0]))
                              and np.all(np.diff(wa) >= -0.01 * (wa[-1] - wa[0])))


def test_unwritable_out_is_a_typed_error_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    bad = blocker / "paper"
    assert cli.main(["reproduce", "--out", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "cannot be written" in err and "Traceback" not in err
    with pytest.raises(OutputError):
        reproduce(bad)
    assert not bad.exists()


@pytest.mark.parametrize("dt", ["0", "-0.01", "nan"])
def test_bad_dt_is_a_config_error(tmp_path: Path, capsys: pytest.CaptureFixture, dt: str) -> None:
    assert cli.main(["reproduce", "--out", str(tmp_path), "--dt", dt]) == 2
    assert "dt" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.npz"))


@pytest.mark.slow
def test_worker_processes_give_the_same_runs_as_one_process(tmp_path: Path) -> None:
    a = reproduce(tmp_path / "pool", dt=0.05, figures=False, workers=2)
    b = reproduce(tmp_path / "inline", dt=0.05, figures=False, workers=1)
    assert a.params["workers"] == 2 and b.params["workers"] == 1
    for name, ra in a.runs.items():
        rb = b.runs[name]
        for key in ("t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm"):
            assert np.array_equal(getattr(ra, key), getattr(rb, key)), (name, key)
    assert [c.to_dict()["measured"] for c in a.claims] == [c.to_dict()["measured"] for c in b.claims]
    assert not list((tmp_path / "pool").glob("*.png"))


def test_a_run_that_stops_early_is_kept_and_its_claims_do_not_hold(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import wdcmm_qp.simulator as simulator
    from wdcmm_qp.errors import SimulationError
    from wdcmm_qp.result import SimulationResult

    real = simulator.simulate

    def failing_on_v(robot, formulation, task, **kw):  # type: ignore[no-untyped-def]
        res = real(robot, formulation, task, **kw)
        if task.name != "v" or formulation != "wdcmm":
            return res
        k = 50
        part = SimulationResult(*(getattr(res, a)[:k] for a in ("t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm",
                                                               "compute_time")),
                                params=res.params, events={"error": "injected failure"})
        raise SimulationError("injected failure", result=part, step=k, time=float(res.t[k]))

    monkeypatch.setattr(simulator, "simulate", failing_on_v)
    rep = reproduce(tmp_path, dt=0.05, figures=False, workers=1, compare=())
    assert set(rep.errors) == {"v_scheme2"} and not rep.complete
    with np.load(tmp_path / "v_scheme2.npz") as z:
        assert z["t"].shape == (50,)
    for c in rep.claims:
        if "v_scheme2" in c.runs:
            assert not c.holds and "stopped early" in c.reason
    assert "stopped early" not in rep.claim("circle.s2.max_error").reason
    assert "v_scheme2" in (tmp_path / "report.md").read_text()


# -- readings ------------------------------------------------------------------------------------
def _saltus(arr: dict[str, np.ndarray]) -> tuple[float, float]:
    """(time of the peak joint acceleration [s], max |theta-dot| [rad/s]) from the arrays alone."""
    thd = arr["qdot"][:, 2:]
    acc = np.abs(np.diff(thd, axis=0)).max(axis=1) / np.diff(arr["t"])
    return float(arr["t"][int(np.argmax(acc))]), float(np.abs(thd).max())


def test_default_reading_puts_the_saltus_near_8_s(repro: tuple[int, Path, str], claims_doc: dict) -> None:
    """Under the default reading the circle's Scheme-1 saltus is near 8 s with more than 1.5 rad/s (paper:
    about 8 s, over 1.5 rad/s); measured 8.37 s, 1.81 rad/s. Under the baseline reading: 5.02 s, 0.84 rad/s."""
    out = repro[1]
    assert claims_doc["params"]["reading"] == DEFAULT_READING == "behind-cw"
    t_s, peak = _saltus(_load(out, "circle_scheme1"))
    assert abs(t_s - 8.0) <= 1.0 and peak > 1.5, (t_s, peak)
    assert _claim(claims_doc, "circle.s1.saltus_time")["holds"]
    assert _claim(claims_doc, "circle.s1.max_theta_dot")["holds"]
    t_b, peak_b = _saltus(_load(out / "readings" / "baseline", "circle_scheme1"))
    assert abs(t_b - 5.0) < 0.5 and peak_b < 1.0, (t_b, peak_b)
    run = json.loads((out / "circle_scheme1.json").read_text())["params"]["task"]
    assert (run["centre_frame"], run["sense"]) == ("platform", "cw")
    v = json.loads((out / "v_scheme2.json").read_text())["params"]["task"]
    assert v["timing"] == "corners"


def test_claims_under_every_reading(repro: tuple[int, Path, str], claims_doc: dict) -> None:
    out = repro[1]
    doc = claims_doc
    assert list(doc["readings"]) == ["behind-cw", "baseline"]
    ids = claim_ids()
    for name, r in doc["readings"].items():
        assert [c["id"] for c in r["claims"]] == ids and r["summary"]["total"] == 20
        assert r["reading"]["name"] == name and r["reading"]["choices"]
        assert r["summary"]["holds"] == sum(c["holds"] for c in r["claims"])
    assert [c["holds"] for c in doc["readings"]["behind-cw"]["claims"]] == [c["holds"] for c in doc["claims"]]
    table = doc["claim_by_reading"]
    assert list(table) == ids
    base = {c["id"]: c for c in doc["readings"]["baseline"]["claims"]}
    for cid, row in table.items():
        assert set(row["by_reading"]) == {"behind-cw", "baseline"}
        assert row["by_reading"]["baseline"] == base[cid]["holds"]
        assert sorted(row["holds"] + row["misses"]) == ["baseline", "behind-cw"]
    # the baseline's saltus is at 5 s: that claim misses there, and the choices it differs in are named
    row = table["circle.s1.saltus_time"]
    assert row["misses"] == ["baseline"] and row["holds"] == ["behind-cw"]
    assert set(row["nearest_holding"]["baseline"]["differs_in"]) == {"circle centre", "circle sense"}
    assert set(table["v.s2.error_at_turn"]["depends_on"]) <= {"V corner"}  # circle choices cannot matter
    text = (out / "report.md").read_text()
    assert "## Every claim under every reading" in text
    section = text.split("## Every claim under every reading")[1].split("### Criteria")[0]
    for cid in ids:
        assert sum(line.startswith(f"| `{cid}` |") for line in section.splitlines()) == 1
    assert "| `behind-cw` (default) |" in section and "| `baseline` |" in section
    assert "`circle.s1.saltus_time` misses under `baseline`" in text and "circle sense" in text


def test_every_reading_by_default_and_shared_runs_once(tmp_path: Path) -> None:
    msgs: list[str] = []
    rep = reproduce(tmp_path, dt=0.1, figures=False, workers=1, progress=msgs.append)
    assert list(rep.readings) == [DEFAULT_READING, *[n for n in READINGS if n != DEFAULT_READING]]
    # baseline-cw shares the V runs of baseline, behind-ccw the V runs of behind-cw: 5 x 4 - 4 runs
    assert len(msgs) == 4 * len(READINGS) - 4
    for name, oc in rep.readings.items():
        assert len(oc.claims) == 20 and set(oc.runs) == {s.name for s in RUNS}
        d = tmp_path if name == DEFAULT_READING else tmp_path / "readings" / name
        assert all((d / f"{s.name}.npz").exists() for s in RUNS)
    a, b = rep.readings["baseline"].runs["v_scheme2"], rep.readings["baseline-cw"].runs["v_scheme2"]
    assert a is b
    for ext in ("npz", "json"):  # the shared run's files in both readings' directories, the same
        one, two = (tmp_path / "readings" / n / f"v_scheme2.{ext}" for n in ("baseline", "baseline-cw"))
        assert one.read_bytes() == two.read_bytes()
        assert rep.paths[f"readings/baseline-cw/v_scheme2.{ext}"] == two
    adaptive = rep.readings["behind-cw-rk45"].runs["circle_scheme2"]
    assert adaptive.params["kernel"]["compiled"] and "fallback" not in adaptive.params["kernel"]
    assert rep.readings["behind-cw-rk45"].runs["circle_scheme2"].params["integrator"] == "RK45"
    doc = json.loads((tmp_path / "claims.json").read_text())
    assert list(doc["readings"]) == list(rep.readings)


def test_unknown_reading_is_a_config_error_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["reproduce", "--out", str(tmp_path / "o"), "--reading", "upside-down"]) == 2
    err = capsys.readouterr().err
    assert "upside-down" in err and "behind-cw" in err
    assert cli.main(["reproduce", "--out", str(tmp_path / "o"), "--compare", "baseline,nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match="nope"):
        reproduce(tmp_path / "p", compare=["nope"])
    assert not list((tmp_path / "p").glob("*.npz"))
