"""The HTML viewer in a real headless browser (Chromium from the system, driven by Playwright).

Skipped, with the reason, when the ``playwright`` package or a Chromium binary is missing
(``.ci/run`` installs Chromium from the system packages). Playwright's own browser downloads
are never used: the tests launch the system's Chromium through ``executable_path``.
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import dipolarnav as dn
from dipolarnav import viewer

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

# Headless without a GPU: WebGL (Plotly's 3D scene) is drawn by SwiftShader through ANGLE.
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 900, "height": 600}


@pytest.fixture(scope="module")
def run_and_page(tmp_path_factory):
    traj = dn.simulate(dn.scenarios.paper(), duration=5.0)
    path = viewer.write_html(traj, tmp_path_factory.mktemp("viewer") / "viewer.html")
    return traj, path


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS, headless=True)
        yield b
        b.close()


@pytest.fixture(scope="module")
def page(browser, run_and_page):
    """The viewer page, loaded from file://, every request other than the file itself refused."""
    _, path = run_and_page
    pg = browser.new_page(viewport=VIEWPORT)
    pg.problems = []  # console errors and uncaught exceptions
    pg.fetched = []  # requests for anything but the page itself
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
    pg.wait_for_timeout(300)  # let WebGL finish the first frame
    yield pg
    pg.close()


def _scene_pixels(pg) -> np.ndarray:
    png = pg.locator(f"#{viewer.SCENE_DIV}").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def _vehicle(pg) -> dict:
    return pg.evaluate(
        """() => { const D = DIPOLARNAV_DATA, gd = document.getElementById(D.sceneDiv);
                   const v = gd.data[D.vehicleTrace], p = gd.data[D.vehicleTrace + 1];
                   return { x: Array.from(v.x), y: Array.from(v.y), z: Array.from(v.z),
                            px: p.x[0], py: p.y[0], pz: p.z[0],
                            cursor: document.getElementById(D.plotsDiv).layout.shapes[0].x0,
                            readout: document.getElementById("dipolarnav-readout").textContent,
                            index: window.dipolarnavViewer.index,
                            shown: window.dipolarnavViewer.shown }; }""")


def _move_slider(pg, key: str | None = None, value: int | None = None) -> None:
    slider = pg.locator(f"#{viewer.SLIDER_ID}")
    if key is not None:
        slider.focus()
        slider.press(key)
    else:
        slider.fill(str(value))
    target = int(slider.input_value())
    pg.wait_for_function(f"window.dipolarnavViewer.shown === {target}", timeout=30_000)
    pg.wait_for_timeout(200)


def test_page_loads_offline_without_errors(page):
    assert page.problems == []
    assert page.fetched == []
    assert page.evaluate(f"document.querySelectorAll('#{viewer.SCENE_DIV} canvas').length") > 0
    n = page.evaluate("window.dipolarnavViewer.n")
    assert n > 100 and page.locator(f"#{viewer.SLIDER_ID}").get_attribute("max") == str(n - 1)
    assert page.evaluate("typeof Plotly.version") == "string"


def test_scene_is_drawn(page):
    drawn = _scene_pixels(page)
    colours = len(np.unique(drawn.reshape(-1, 3), axis=0))
    assert colours > 200, colours
    assert drawn.std() > 10
    # Hide every trace: what changes is what WebGL drew of the path, the obstacles and glyphs.
    page.evaluate(f"Plotly.restyle('{viewer.SCENE_DIV}', {{visible: false}})")
    page.wait_for_timeout(300)
    empty = _scene_pixels(page)
    page.evaluate(f"Plotly.restyle('{viewer.SCENE_DIV}', {{visible: true}})")
    page.wait_for_timeout(300)
    changed = np.any(np.abs(drawn - empty) > 24, axis=2).mean()
    assert changed > 0.01, changed
    assert page.problems == []


def test_slider_moves_the_vehicle_and_the_cursor(page, run_and_page):
    traj, _ = run_and_page
    before = _vehicle(page)
    pixels_before = _scene_pixels(page)
    _move_slider(page, key="End")
    after = _vehicle(page)
    n = page.evaluate("window.dipolarnavViewer.n")
    assert after["index"] == after["shown"] == n - 1
    # The vehicle now sits on the last sample (scene axes: east, north, down) ...
    last = traj.states[-1]
    assert (after["px"], after["py"], after["pz"]) == pytest.approx(
        (last[1], last[0], last[2]), abs=1e-3)
    assert np.hypot(after["px"] - before["px"], after["py"] - before["py"]) > 10
    assert after["cursor"] == pytest.approx(traj.t[-1]) and before["cursor"] == traj.t[0]
    assert f"t = {traj.t[-1]:.3f} s" in after["readout"]
    # ... turned by its attitude: the glyph is position + L * R(attitude) * body vertices.
    glyph = np.column_stack([after["y"], after["x"], after["z"]])  # back to NED
    rotation = Rotation.from_euler("ZYX", last[3:][::-1])
    length = np.linalg.norm(glyph[0] - last[:3]) / np.linalg.norm(viewer.GLYPH_VERTICES[0])
    expected = last[:3] + length * rotation.apply(viewer.GLYPH_VERTICES)
    np.testing.assert_allclose(glyph, expected, atol=2e-3 * length)
    # The picture changed too (where the vehicle was and is), and only because it moved: two
    # pictures of the same state are the same.
    pixels_after = _scene_pixels(page)
    moved = np.any(np.abs(pixels_after - pixels_before) > 24, axis=2).sum()
    assert moved > 100, moved
    assert np.any(np.abs(_scene_pixels(page) - pixels_after) > 24, axis=2).sum() == 0
    if os.environ.get("DIPOLARNAV_SCREENSHOTS"):  # to look at what the test saw
        folder = Path(os.environ["DIPOLARNAV_SCREENSHOTS"])
        for name, pixels in (("before", pixels_before), ("after", pixels_after)):
            Image.fromarray(pixels.astype(np.uint8)).save(folder / f"scene-{name}.png")
    assert page.problems == []


def test_slider_midway_shows_that_sample(page, run_and_page):
    traj, _ = run_and_page
    n = page.evaluate("window.dipolarnavViewer.n")
    k = n // 2
    camera = f"document.getElementById('{viewer.SCENE_DIV}').layout.scene.camera.eye"
    page.evaluate(f"Plotly.relayout('{viewer.SCENE_DIV}', "
                  "{'scene.camera.eye': {x: 0.3, y: 2.0, z: 0.4}})")
    _move_slider(page, value=k)
    assert page.evaluate(camera) == {"x": 0.3, "y": 2.0, "z": 0.4}  # the user's view is kept
    state = _vehicle(page)
    t_k = page.evaluate(f"DIPOLARNAV_DATA.frames.t[{k}]")
    i = int(np.argmin(np.abs(traj.t - t_k)))
    assert traj.t[i] == pytest.approx(t_k, abs=1e-6)
    assert (state["px"], state["py"], state["pz"]) == pytest.approx(
        (traj.states[i, 1], traj.states[i, 0], traj.states[i, 2]), abs=1e-3)
    assert state["cursor"] == pytest.approx(t_k)
    markers = page.evaluate(
        f"""() => {{ const gd = document.getElementById("{viewer.PLOTS_DIV}");
                     return DIPOLARNAV_DATA.markerTraces.map(j => [gd.data[j].x[0], gd.data[j].y[0]]); }}""")
    values = [traj.potential[i], traj.clearance[i], *traj.commands[i], traj.yaw_rate[i]]
    np.testing.assert_allclose([m[0] for m in markers], t_k)
    np.testing.assert_allclose([m[1] for m in markers], values, rtol=1e-8, atol=1e-10)
    assert page.problems == []


def test_play_button_advances_the_vehicle(page):
    _move_slider(page, key="Home")
    page.locator("#dipolarnav-play").click()
    page.wait_for_function("window.dipolarnavViewer.shown > 0", timeout=30_000)
    page.locator("#dipolarnav-play").click()  # pause
    assert page.evaluate("window.dipolarnavViewer.index") > 0
    assert page.problems == []


def test_view_buttons_switch_between_the_path_and_the_whole_workspace(page, run_and_page):
    traj, _ = run_and_page
    radius = traj.scenario.world.radius
    zrange = f"document.getElementById('{viewer.SCENE_DIV}').layout.scene.zaxis.range"
    path_range = page.evaluate(zrange)
    assert path_range[0] > path_range[1] and path_range[0] - path_range[1] < 2 * radius
    page.get_by_text("whole workspace").click()
    page.wait_for_function(f"{zrange}[0] > {radius}", timeout=30_000)
    assert page.evaluate(zrange) == pytest.approx([1.02 * radius, -1.02 * radius])
    page.get_by_text("zoom on path").click()
    page.wait_for_function(f"{zrange}[0] < {radius}", timeout=30_000)
    assert page.evaluate(zrange) == pytest.approx(path_range)
    assert page.problems == []


_BOXES = """() => {
  const box = (e) => { const b = e.getBoundingClientRect();
                       return [b.left, b.top, b.right, b.bottom]; };
  const all = (root, sel) => Array.from(document.querySelectorAll(root + " " + sel))
    .filter((e) => e.getBoundingClientRect().width > 0).map(box);
  document.querySelectorAll(".modebar").forEach((m) => { m.style.opacity = 1; });
  const out = { viewport: [0, 0, window.innerWidth, window.innerHeight],
                scroll: [document.documentElement.scrollWidth,
                         document.documentElement.scrollHeight] };
  for (const [name, id] of [["scene", D_SCENE], ["plots", D_PLOTS]]) {
    const root = "#" + id;
    out[name] = { pane: box(document.querySelector(root)),
                  svg: all(root, ".main-svg"),
                  legend: all(root, ".legend"),
                  titles: all(root, "g[class*='title'] text"),
                  ticks: all(root, ".xtick text, .ytick text"),
                  modebar: all(root, ".modebar"),
                  buttons: all(root, ".updatemenu-container") };
  }
  return out; }"""


def _overlap(a, b) -> bool:
    return min(a[2], b[2]) - max(a[0], b[0]) > 0.5 and min(a[3], b[3]) - max(a[1], b[1]) > 0.5


def _inside(inner, outer) -> bool:
    """Within ``outer``, give or take the pixel Plotly rounds a fractional pane height up to."""
    return (inner[0] >= outer[0] - 1.5 and inner[1] >= outer[1] - 1.5
            and inner[2] <= outer[2] + 1.5 and inner[3] <= outer[3] + 1.5)


@pytest.mark.parametrize("size", [(900, 600), (1280, 760)])
def test_layout_nothing_clipped_and_no_legend_over_a_title(browser, run_and_page, size, tmp_path):
    """Each pane's plot fits its pane and the window (nothing cut at the bottom), the toolbar
    lies wholly inside its pane, and no legend covers an axis title or tick label (the
    bounding boxes the browser laid out)."""
    _, path = run_and_page
    pg = browser.new_page(viewport={"width": size[0], "height": size[1]})
    pg.goto(path.resolve().as_uri())
    pg.wait_for_function("window.dipolarnavViewer && window.dipolarnavViewer.ready",
                         timeout=60_000)
    pg.wait_for_timeout(300)
    boxes = pg.evaluate(_BOXES.replace("D_SCENE", f"'{viewer.SCENE_DIV}'")
                        .replace("D_PLOTS", f"'{viewer.PLOTS_DIV}'"))
    assert boxes["scroll"] == [size[0], size[1]]  # the page fits the window
    for name in ("scene", "plots"):
        pane = boxes[name]["pane"]
        assert _inside(pane, boxes["viewport"]), name
        for svg in boxes[name]["svg"]:
            assert _inside(svg, pane), (name, svg, pane)
        assert boxes[name]["modebar"], f"{name}: no toolbar"
        for bar in boxes[name]["modebar"]:
            assert _inside(bar, pane), (name, bar, pane)
            for other in boxes[name]["legend"] + boxes[name]["buttons"]:
                assert not _overlap(bar, other), (name, bar, other)
        if name == "scene":  # 3D titles are drawn by WebGL: the legend keeps out of the scene
            share = pg.evaluate(f"document.getElementById('{viewer.SCENE_DIV}')"
                                ".layout.scene.domain.x[1]")
            for legend in boxes[name]["legend"]:
                assert legend[0] >= pane[0] + share * (pane[2] - pane[0]) - 0.5
        else:
            assert len(boxes[name]["titles"]) == 5
            for title in boxes[name]["titles"]:
                for tick in boxes[name]["ticks"]:
                    assert not _overlap(title, tick), (name, title, tick)
        for legend in boxes[name]["legend"]:
            assert _inside(legend, pane), (name, legend)
            for title in boxes[name]["titles"] + boxes[name]["ticks"]:
                assert not _overlap(legend, title), (name, legend, title)
    if os.environ.get("DIPOLARNAV_SCREENSHOTS"):
        pg.screenshot(path=str(Path(os.environ["DIPOLARNAV_SCREENSHOTS"])
                               / f"viewer-{size[0]}x{size[1]}.png"))
    pg.close()


def test_readout_shows_wrapped_angles(page, run_and_page):
    traj, _ = run_and_page
    t = np.array(page.evaluate("DIPOLARNAV_DATA.frames.t"))
    k = int(np.argmin(np.abs(t - 1.0)))  # the bank is -3.59 rad (-206 deg) there
    _move_slider(page, value=k)
    readout = _vehicle(page)["readout"]
    bank = float(readout.split("bank ")[1].split("\u00b0")[0])
    assert -180.0 < bank <= 180.0
    j = int(np.argmin(np.abs(traj.t - t[k])))
    assert bank == pytest.approx(np.degrees(np.angle(np.exp(1j * traj.attitudes[j, 0]))), abs=0.1)
    assert page.problems == []
