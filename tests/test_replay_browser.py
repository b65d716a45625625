"""The replay page in a real browser: headless Chromium, with no network, draws the 3-D scene.

Needs /usr/bin/chromium (Debian's package; ``.ci/install-browser`` installs it). Skipped without it,
unless ``WDCMM_REQUIRE_BROWSER=1`` (set in CI), where its absence is a failure.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp import CircleTask, Kinematics, load_robot, simulate
from wdcmm_qp.replay import build_scene
from wdcmm_qp.replay.html import COLOURS, build_figure, write_html

CHROMIUM = Path("/usr/bin/chromium")
WIDTH, HEIGHT = 1400, 800


@pytest.fixture(scope="module")
def browser() -> Path:
    if not os.access(CHROMIUM, os.X_OK):
        if os.environ.get("WDCMM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"WDCMM_REQUIRE_BROWSER=1 but {CHROMIUM} is missing (run .ci/install-browser)")
        pytest.skip(f"{CHROMIUM} is not installed (run .ci/install-browser; Debian package 'chromium')")
    return CHROMIUM


@pytest.fixture(scope="module")
def scene():  # type: ignore[no-untyped-def]
    kin = Kinematics(load_robot("wmsdm"))
    res = simulate(kin.robot, "wdcmm", CircleTask(duration=4.0, radius=0.6), dt=0.05, kinematics=kin)
    return build_scene(res, kin, max_frames=40, label="browser test")


def _screenshot(browser: Path, page: Path, tmp: Path, *extra: str) -> np.ndarray:
    """The page as headless Chromium draws it, (HEIGHT, WIDTH, 3); every host name unresolvable, no proxy."""
    from PIL import Image

    profile = tmp / f"profile-{page.stem}-{len(extra)}"
    profile.mkdir()
    shot = tmp / f"{page.stem}-{len(extra)}.png"
    cmd = [str(browser), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--host-resolver-rules=MAP * ~NOTFOUND", "--no-proxy-server",
           f"--window-size={WIDTH},{HEIGHT}", "--virtual-time-budget=15000", f"--screenshot={shot}", *extra,
           page.resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-2000:]
    with Image.open(shot) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def _count(img: np.ndarray, colour: str, tol: int = 20) -> int:
    """Pixels within ``tol`` (per channel) of ``colour``."""
    rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(img - rgb).max(axis=2) <= tol).sum())


def _regions(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 3-D scene's inside (below the legend, right of the colour bar, above the slider) and the side plots."""
    return img[int(0.15 * HEIGHT):int(0.78 * HEIGHT), int(0.1 * WIDTH):int(0.62 * WIDTH)], img[:, int(0.68 * WIDTH):]


def test_the_page_draws_the_scene_offline(browser: Path, scene, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    page = write_html(scene, tmp_path / "replay.html")
    inside, side = _regions(_screenshot(browser, page, tmp_path))
    # the 3-D scene (WebGL): the arm's links, the desired path and the platform, in their own colours
    assert _count(inside, COLOURS["arm"]) > 200, "no arm drawn in the 3-D scene"
    assert _count(inside, COLOURS["desired"]) > 100, "no desired path drawn in the 3-D scene"
    assert _count(inside, COLOURS["body"], tol=10) > 50, "no platform drawn in the 3-D scene"
    # the side plots: w_arm(t) and the error
    assert _count(side, COLOURS["w_arm"]) > 100 and _count(side, COLOURS["error"]) > 100
    assert _count(side, COLOURS["arm"]) == 0  # the arm colour belongs to the scene alone


def test_the_check_sees_a_scene_that_was_not_drawn(browser: Path, scene, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # controls: the checks above fail when WebGL is off (plotly shows its message instead) ...
    page = write_html(scene, tmp_path / "replay.html")
    inside, _side = _regions(_screenshot(browser, page, tmp_path, "--disable-3d-apis"))
    assert _count(inside, COLOURS["arm"]) == 0 and _count(inside, COLOURS["desired"]) == 0
    # ... and when the page needs the network for plotly.js (nothing is drawn at all)
    import plotly.io as pio

    cdn = tmp_path / "cdn.html"
    pio.write_html(build_figure(scene), cdn, include_plotlyjs="cdn", validate=False, auto_play=False)
    inside, side = _regions(_screenshot(browser, cdn, tmp_path))
    assert _count(inside, COLOURS["arm"]) == 0 and _count(side, COLOURS["w_arm"]) == 0
