"""The fleet viewer in a real headless browser (system Chromium driven by Playwright).

Skipped, with the reason, when the ``playwright`` package or a Chromium binary is missing, as
tests/test_viewer_browser.py is; Playwright's own browser downloads are never used.
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from _fleets import mixed_fleet

from dipolarnav import viewer
from dipolarnav.fleet import simulate_fleet
from dipolarnav.viewer import fleet_keep_indices, write_fleet_html

try:
    from playwright import sync_api
except ImportError:
    pytest.skip("playwright is not installed (it is in the test extras)", allow_module_level=True)
try:
    from PIL import Image
except ImportError:
    pytest.skip("Pillow is not installed (Matplotlib brings it)", allow_module_level=True)


def _chromium() -> str | None:
    for candidate in (os.environ.get("DIPOLARNAV_CHROMIUM"), "/usr/bin/chromium",
                      shutil.which("chromium"), shutil.which("chromium-browser")):
        if candidate and Path(candidate).is_file():
            return candidate
    return None


CHROMIUM = _chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium at /usr/bin/chromium (apt-get install chromium)")

LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


@pytest.fixture(scope="module")
def run_and_page(tmp_path_factory):
    traj = simulate_fleet(mixed_fleet(), engine="reference")
    return traj, write_fleet_html(traj, tmp_path_factory.mktemp("fleet") / "fleet.html")


@pytest.fixture(scope="module")
def page(run_and_page):
    _, path = run_and_page
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS, headless=True)
        pg = browser.new_page(viewport={"width": 1100, "height": 650})
        pg.problems, pg.fetched = [], []
        pg.on("console", lambda m: pg.problems.append(f"console {m.type}: {m.text}")
              if m.type == "error" else None)
        pg.on("pageerror", lambda e: pg.problems.append(f"page error: {e}"))
        url = path.resolve().as_uri()

        def route(r):
            if r.request.url == url:
                r.continue_()
            else:
                pg.fetched.append(r.request.url)
                r.abort()

        pg.route("**/*", route)
        pg.goto(url)
        pg.wait_for_function("window.dipolarnavViewer && window.dipolarnavViewer.ready",
                             timeout=60_000)
        pg.wait_for_timeout(300)
        yield pg
        browser.close()


def _fleet(pg) -> dict:
    return pg.evaluate(
        """() => { const D = DIPOLARNAV_DATA, gd = document.getElementById(D.sceneDiv);
                   const v = gd.data[D.vehicleTrace], tr = gd.data[D.trailTrace];
                   return { x: Array.from(v.x), y: Array.from(v.y), z: Array.from(v.z),
                            symbol: Array.from(v.marker.symbol),
                            trail: Array.from(tr.x).length,
                            cursor: document.getElementById(D.plotsDiv).layout.shapes[0].x0,
                            readout: document.getElementById("dipolarnav-readout").textContent,
                            shown: window.dipolarnavViewer.shown }; }""")


def _move_slider(pg, key: str | None = None, value: int | None = None) -> int:
    slider = pg.locator(f"#{viewer.SLIDER_ID}")
    if key is not None:
        slider.focus()
        slider.press(key)
    else:
        slider.fill(str(value))
    target = int(slider.input_value())
    pg.wait_for_function(f"window.dipolarnavViewer.shown === {target}", timeout=30_000)
    pg.wait_for_timeout(200)
    return target


def _pixels(pg) -> np.ndarray:
    png = pg.locator(f"#{viewer.SCENE_DIV}").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def test_page_loads_offline_and_draws_the_paths(page, run_and_page):
    traj, _ = run_and_page
    assert page.problems == [] and page.fetched == []
    n = page.evaluate("window.dipolarnavViewer.n")
    assert n == len(fleet_keep_indices(traj))
    # The page drew every vehicle's path from the frames: n points and a break each.
    points = page.evaluate("""() => { const D = DIPOLARNAV_DATA;
        return document.getElementById(D.sceneDiv).data[D.pathsTrace].x.length; }""")
    assert points == traj.n * (n + 1)


def test_the_slider_moves_every_vehicle(page, run_and_page):
    traj, _ = run_and_page
    keep = fleet_keep_indices(traj)
    before = _fleet(page)
    pixels_before = _pixels(page)
    k = _move_slider(page, value=len(keep) // 2)
    middle = _fleet(page)
    p = traj.positions[keep[k]]
    np.testing.assert_allclose(middle["x"], p[:, 1], atol=1e-3)  # east, north, down
    np.testing.assert_allclose(middle["y"], p[:, 0], atol=1e-3)
    np.testing.assert_allclose(middle["z"], p[:, 2], atol=1e-3)
    moved = np.hypot(np.subtract(middle["x"], before["x"]), np.subtract(middle["y"], before["y"]))
    assert np.all(moved > 1.0), moved
    assert middle["cursor"] == pytest.approx(traj.t[keep[k]], abs=1e-6)
    assert f"t = {traj.t[keep[k]]:.3f} s" in middle["readout"]
    i, j = traj.separation_pair[keep[k]]
    if i >= 0:
        assert f"closest pair {i}-{j}: gap" in middle["readout"]
    else:  # nobody within d_s of anybody
        assert "no pair within the sensing radius" in middle["readout"]
    # Where a pair is within d_s, the readout names it and its gap.
    near = int(np.flatnonzero(traj.separation_pair[keep, 0] >= 0)[-1])
    _move_slider(page, value=near)
    i, j = traj.separation_pair[keep[near]]
    gap = traj.separation[keep[near]]
    readout = _fleet(page)["readout"]
    assert f"closest pair {i}-{j}: gap " in readout
    assert float(readout.split("gap ")[1]) == pytest.approx(gap, rel=1e-3)
    _move_slider(page, value=k)
    # Each vehicle's trail: the samples up to this one (at most the trail's), and a break.
    trail = page.evaluate("DIPOLARNAV_DATA.frames.trail")
    assert middle["trail"] == traj.n * (min(k, trail) + 2)
    assert np.any(np.abs(_pixels(page) - pixels_before) > 24, axis=2).sum() > 50
    # At the end every vehicle has left the world: all crosses where they left.
    _move_slider(page, key="End")
    end = _fleet(page)
    assert end["symbol"] == ["x"] * traj.n and not traj.active[-1].any()
    np.testing.assert_allclose(end["x"], traj.positions[-1, :, 1], atol=1e-3)
    assert "in the world 0/4" in end["readout"] and "no pair within the sensing radius" in end["readout"]
    assert page.problems == []


def test_play_advances_the_fleet(page):
    _move_slider(page, key="Home")
    page.locator("#dipolarnav-play").click()
    page.wait_for_function("window.dipolarnavViewer.shown > 0", timeout=30_000)
    page.locator("#dipolarnav-play").click()
    assert page.evaluate("window.dipolarnavViewer.index") > 0
    assert page.problems == []
