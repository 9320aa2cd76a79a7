"""The fleet viewer page, read back in Python: self-contained, the data it carries is the run's,
and the file stays bounded for hundreds of vehicles."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest
from _fleets import mixed_fleet, straight_fleet, swap_fleet

from dipolarnav import viewer
from dipolarnav._errors import DipolarNavError
from dipolarnav.figures._scene import collision_points
from dipolarnav.fleet import simulate_fleet
from dipolarnav.viewer import (
    MIN_SAMPLES,
    POSITION_BUDGET,
    fleet_keep_indices,
    fleet_viewer_html,
    write_fleet_html,
)


@pytest.fixture(scope="module")
def mixed():
    return simulate_fleet(mixed_fleet(), engine="reference")


def _data(page: str) -> dict:
    match = re.search(r"const DIPOLARNAV_DATA = (\{.*?\});</script>", page, re.S)
    assert match, "no data block"
    return json.loads(match.group(1))


def _positions(frames: dict) -> np.ndarray:
    raw = np.frombuffer(base64.b64decode(frames["positions"]), dtype="<f4")
    return raw.reshape(frames["n"], frames["vehicles"], 3)


def _array(value) -> np.ndarray:
    """A trace's array as Plotly's JSON holds it: a list, or typed ``{"dtype", "bdata"}``."""
    if isinstance(value, dict):
        out = np.frombuffer(base64.b64decode(value["bdata"]), dtype=value["dtype"])
        return out.reshape(value["shape"]) if "shape" in value else out
    return np.asarray(value)


def _trace(figure: dict, name: str) -> dict:
    return next(tr for tr in figure["data"] if tr.get("name") == name)


def test_page_is_self_contained_and_titled(mixed, tmp_path):
    path = write_fleet_html(mixed, tmp_path / "fleet.html")
    page = path.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "plotly.js" in page[:5000]  # Plotly's JavaScript is embedded ...
    assert not re.search(r"<script[^>]+src=", page)  # ... and nothing is fetched
    assert "<title>dipolarnav fleet viewer: mixed</title>" in page
    assert "mixed: 4 vehicles, collision: " in page
    assert f'id="{viewer.SLIDER_ID}"' in page


def test_frames_hold_every_vehicle_at_every_kept_sample(mixed):
    data = _data(fleet_viewer_html(mixed))
    frames = data["frames"]
    keep = fleet_keep_indices(mixed)
    assert frames["n"] == len(keep) and frames["vehicles"] == 4
    np.testing.assert_allclose(frames["t"], mixed.t[keep], atol=1e-6)
    ned = mixed.positions[keep]
    np.testing.assert_allclose(_positions(frames), ned[..., [1, 0, 2]], rtol=1e-6, atol=1e-4)
    active = np.frombuffer(base64.b64decode(frames["active"]), dtype=np.uint8)
    np.testing.assert_array_equal(active.reshape(len(keep), 4), mixed.active[keep])
    # The readout's closest pair is the trajectory's.
    assert frames["pair"] == mixed.separation_pair[keep].tolist()
    gap = [None if not np.isfinite(g) else g for g in mixed.separation[keep]]
    assert [g is None for g in frames["values"][0]] == [g is None for g in gap]
    np.testing.assert_allclose([g for g in frames["values"][0] if g is not None],
                               [g for g in gap if g is not None], atol=1e-6)


def test_scene_has_the_world_the_fleet_and_the_collision(mixed):
    data = _data(fleet_viewer_html(mixed))
    scene = data["scene"]
    names = [tr.get("name") for tr in scene["data"]]
    assert names[:2] == ["obstacle 0", "workspace boundary"]
    assert {"paths", "starts", "goals", "goal headings", "collisions", "trails",
            "vehicles"} <= set(names)
    assert names.index("trails") == data["trailTrace"]
    assert names.index("vehicles") == data["vehicleTrace"]
    assert names.index("paths") == data["pathsTrace"]
    vehicles = _trace(scene, "vehicles")
    first = mixed.positions[0]
    np.testing.assert_allclose(_array(vehicles["x"]), first[:, 1])  # east, north, down
    np.testing.assert_allclose(_array(vehicles["y"]), first[:, 0])
    assert vehicles["marker"]["symbol"] == ["circle"] * 4
    starts = _trace(scene, "starts")
    np.testing.assert_allclose(_array(starts["y"]),
                               [v.start.position[0] for v in mixed.scenario.vehicles])
    (_, _, t, point), = collision_points(mixed)
    crash = _trace(scene, "collisions")
    assert [float(_array(crash[k])[0]) for k in "xyz"] == pytest.approx(
        [point[1], point[0], point[2]])
    assert crash["text"] == [f"collision 0-1 at t = {t:.4g} s"]
    # The scene's z axis is drawn reversed: up on screen is -z (NED).
    zrange = scene["layout"]["scene"]["zaxis"]["range"]
    assert zrange[0] > zrange[1]


def test_plots_show_the_gap_the_contact_line_and_the_collision(mixed):
    data = _data(fleet_viewer_html(mixed))
    plots = data["plots"]
    names = [tr.get("name") for tr in plots["data"]]
    assert names == ["closest pair's gap", "d_s - r_i - r_j", "in the world", "reached",
                     "collisions", "now"]
    assert data["markerTraces"] == [len(names) - 1]
    assert plots["layout"]["shapes"][0]["x0"] == mixed.t[0]  # the cursor
    assert any(s.get("y0") == 0.0 and s.get("y1") == 0.0 for s in plots["layout"]["shapes"])
    assert _array(_trace(plots, "collisions")["x"]).tolist() == [mixed.metrics["collisions"][0][2]]


def test_samples_are_bounded_by_the_position_budget_and_keep_the_closest_approach():
    big = straight_fleet(300, 3000)
    keep = fleet_keep_indices(big, max_samples=1000)
    assert len(keep) <= POSITION_BUDGET // 300 and len(keep) >= MIN_SAMPLES
    assert keep[0] == 0 and keep[-1] == 2999
    assert int(np.argmin(big.separation)) in keep
    page = fleet_viewer_html(big)
    plotly_js = len(viewer.get_plotlyjs())
    # The data beside Plotly: the positions (base64 float32) and little else.
    assert len(page) - plotly_js < 4_000_000, len(page) - plotly_js
    small = straight_fleet(8, 3000)
    assert len(fleet_keep_indices(small, max_samples=1000)) == 1000


def test_a_short_run_keeps_every_sample():
    traj = simulate_fleet(swap_fleet(3, 0.5), engine="reference")
    np.testing.assert_array_equal(fleet_keep_indices(traj), np.arange(len(traj.t)))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"max_samples": 1}, "max_samples: must be an integer of at least 2"),
    ({"trail": -1}, "trail: must be a non-negative integer"),
])
def test_bad_options_are_one_line_naming_the_key(mixed, kwargs, match):
    with pytest.raises(DipolarNavError, match=match):
        fleet_viewer_html(mixed, **kwargs)


def test_not_a_fleet_trajectory_is_refused(tmp_path):
    with pytest.raises(DipolarNavError, match="expected a fleet's Trajectory"):
        write_fleet_html(object(), tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


def test_one_vehicle_has_no_pair_and_no_trail_if_asked():
    traj = simulate_fleet(swap_fleet(1, 0.5), engine="reference")
    data = _data(fleet_viewer_html(traj, trail=0))
    frames = data["frames"]
    assert frames["vehicles"] == 1 and frames["trail"] == 0
    assert set(map(tuple, frames["pair"])) == {(-1, -1)} and set(frames["values"][0]) == {None}
    assert "collisions" not in [tr.get("name") for tr in data["scene"]["data"]]


def test_the_figure_functions_are_public_and_imported_on_first_use():
    # `import dipolarnav` must not pay for Plotly or Matplotlib; `fleet.write_fleet_html` does.
    import subprocess
    import sys

    code = ("import sys, dipolarnav.fleet as f\n"
            "assert 'plotly' not in sys.modules and 'matplotlib' not in sys.modules\n"
            "from dipolarnav.fleet import write_fleet_html, animate_fleet, save_fleet_figures\n"
            "from dipolarnav.figures import _animation; from dipolarnav import viewer\n"
            "from dipolarnav.figures import _fleet as _figures\n"
            "assert write_fleet_html is viewer.write_fleet_html\n"
            "assert animate_fleet is _animation.animate_fleet\n"
            "assert save_fleet_figures is _figures.save_fleet_figures\n"
            "assert {'write_fleet_html', 'animate_fleet', 'save_fleet_figures'} <= set(dir(f))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    from dipolarnav import fleet

    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = fleet.nothing


def test_the_legend_gets_one_colour_string_per_entry(mixed):
    """Plotly's legend takes a trace's colour as one colour: a trace coloured per vehicle (an
    array) in the legend made Chromium log "Invalid color specifier: Array(3)". Such traces
    leave the legend to a point-less proxy of the same name and group, after every trace."""
    scene = _data(fleet_viewer_html(mixed))["scene"]["data"]
    in_legend = [tr for tr in scene if tr.get("showlegend", True)]
    for tr in in_legend:
        for part in ("marker", "line"):
            color = tr.get(part, {}).get("color")
            assert color is None or isinstance(color, str), (tr["name"], part, color)
    per_vehicle = [tr for tr in scene if tr.get("showlegend") is False and tr.get("legendgroup")]
    assert {tr["name"] for tr in per_vehicle} == {"paths", "starts", "goals", "goal headings",
                                                 "vehicles"}
    names = [tr.get("name") for tr in scene]
    for tr in per_vehicle:
        proxy = scene[len(names) - 1 - names[::-1].index(tr["name"])]  # its last namesake
        assert proxy is not tr and proxy["legendgroup"] == tr["name"]
        assert proxy["showlegend"] is True and proxy["x"] == [None]
        assert proxy["mode"] == tr["mode"]
    assert [tr.get("name") for tr in in_legend] == [
        "obstacle 0", "workspace boundary", "collisions", "paths", "starts", "goals",
        "goal headings", "vehicles"]
