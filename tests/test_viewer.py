"""The HTML viewer without a browser: run folders read back, decimation, glyphs, the page, the CLI.

The page in a real browser is tested in ``test_viewer_browser.py``.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import dipolarnav as dn
from dipolarnav import DipolarNavError, Status, viewer
from dipolarnav.results._run_folder import RUN_FILES, TRAJECTORY_COLUMNS


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dipolarnav", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def short_run():
    return dn.simulate(dn.scenarios.paper(), duration=5.0)


@pytest.fixture(scope="module")
def paper_run():
    return dn.simulate(dn.scenarios.paper())


def write_run_folder(traj, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    traj.to_csv(folder / "trajectory.csv")
    traj.to_json(folder / "summary.json")
    (folder / "scenario.toml").write_text(dn.scenario_to_toml(traj.scenario))
    return folder


def array(value) -> np.ndarray:
    """A data array of a Plotly figure's JSON: a list, or a typed array ``{dtype, bdata}``."""
    if isinstance(value, dict):
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
    return np.asarray(value, dtype=float)


def page_data(page: str) -> dict:
    match = re.search(r"<script>const DIPOLARNAV_DATA = (\{.*?\});</script>", page, flags=re.S)
    assert match, "the page's data block is missing"
    return json.loads(match.group(1))


# -- load_run ---------------------------------------------------------------------------------
def test_load_run_gives_back_the_trajectory_exactly(short_run, tmp_path):
    again = dn.load_run(write_run_folder(short_run, tmp_path / "run"))
    for name in ("t", "states", "commands", "potential", "clearance", "nearest", "yaw_rate"):
        np.testing.assert_array_equal(getattr(again, name), getattr(short_run, name), err_msg=name)
    assert again.nearest.dtype.kind == "i"
    assert again.status is Status.TIMEOUT and again.message == short_run.message
    assert again.scenario == short_run.scenario
    assert again.metrics["path_length"] == short_run.metrics["path_length"]


def test_load_run_names_the_missing_files(short_run, tmp_path):
    folder = write_run_folder(short_run, tmp_path / "run")
    (folder / "summary.json").unlink()
    (folder / "scenario.toml").unlink()
    with pytest.raises(DipolarNavError, match="missing summary.json, scenario.toml"):
        dn.load_run(folder)
    with pytest.raises(DipolarNavError, match="no such folder"):
        dn.load_run(tmp_path / "nowhere")


def _insert(lines: list[str], at: int, line: str) -> list[str]:
    return lines[:at] + [line] + lines[at:]


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        (lambda f: f.write_text("t,x\n0,1\n"), "header must be t,x,y,z"),
        (lambda f: f.write_text(",".join(TRAJECTORY_COLUMNS) + "\n"), "no samples"),
        (lambda f: f.write_text("\n".join(_insert(f.read_text().splitlines(), 2, "1,2,3"))),
         "line 3: 3 fields"),
        (lambda f: f.write_text(f.read_text().replace("0.0,", "zero,", 1)), "not a number"),
    ],
)
def test_load_run_rejects_a_malformed_csv(short_run, tmp_path, damage, expected):
    folder = write_run_folder(short_run, tmp_path / "run")
    damage(folder / "trajectory.csv")
    with pytest.raises(DipolarNavError, match=expected):
        dn.load_run(folder)


def test_load_run_rejects_a_bad_summary(short_run, tmp_path):
    folder = write_run_folder(short_run, tmp_path / "run")
    (folder / "summary.json").write_text('{"status": "flying"}')
    with pytest.raises(DipolarNavError, match="status must be one of reached"):
        dn.load_run(folder)
    (folder / "summary.json").write_text("{")
    with pytest.raises(DipolarNavError, match="not valid JSON"):
        dn.load_run(folder)


# -- decimation -------------------------------------------------------------------------------
@st.composite
def signals(draw):
    n = draw(st.integers(50, 3000))
    k = draw(st.integers(1, 5))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    t = np.cumsum(rng.uniform(0.001, 0.1, n))
    series = []
    for _ in range(k):
        steps = rng.normal(size=n) * rng.uniform(0, 1, n) ** draw(st.integers(1, 8))
        jumps = rng.random(n) < 0.002
        steps[jumps] += rng.normal(scale=50.0, size=jumps.sum())
        series.append(np.cumsum(steps))
    if draw(st.booleans()):
        series.append(np.zeros(n))  # a constant series (no variation) must not break it
    return t, series, draw(st.integers(2 + 2 * len(series) + 1, 400))


@settings(max_examples=60, deadline=None)
@given(signals())
def test_keep_indices_keep_the_ends_extremes_and_bound_each_gap(case):
    t, series, max_samples = case
    keep = viewer.keep_indices(t, series, max_samples)
    n = len(t)
    assert len(keep) <= max(max_samples, 0) or n <= max_samples
    assert np.all(np.diff(keep) > 0)
    if n <= max_samples:
        np.testing.assert_array_equal(keep, np.arange(n))
        return
    assert keep[0] == 0 and keep[-1] == n - 1
    for s in series:
        assert np.argmin(s) in keep and np.argmax(s) in keep
    # Between two kept samples a < b, each series varies (over a .. b-1: the last step may be a
    # jump) by at most (1 + number of series) / (samples asked for + 1) of its total variation.
    k = len(series)
    share = (1 + k) / (max_samples - 2 - 2 * k + 1)
    for s in series + [t]:
        change = np.abs(np.diff(s))
        total = change.sum()
        if total == 0:
            continue
        inside = np.array([change[a:b - 1].sum() for a, b in zip(keep[:-1], keep[1:], strict=True)])
        assert inside.max() <= share * total * (1 + 1e-9) + 1e-12


def test_keep_indices_follow_the_fast_start_of_the_paper_run(paper_run):
    traj = paper_run
    keep = viewer.keep_indices(traj.t, [traj.commands[:, 1], traj.potential], 2000)
    assert 1900 <= len(keep) <= 2000
    # The attitude turns in the first second (k_phi = 8): every one of its 100 samples is kept,
    # against fewer than 1 in 10 of the slow approach after t = 100 s.
    assert np.sum(traj.t[keep] < 1.0) == np.sum(traj.t < 1.0) == 100
    assert np.sum(traj.t[keep] > 100.0) < 0.1 * np.sum(traj.t > 100.0)
    with pytest.raises(ValueError, match="max_samples"):
        viewer.keep_indices(traj.t, [], 1)


# -- glyphs -----------------------------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-7, 7), min_size=3, max_size=3),
       st.lists(st.floats(-100, 100), min_size=3, max_size=3), st.floats(0.1, 10))
def test_aircraft_glyph_is_turned_like_scipys_zyx_euler_rotation(attitude, position, size):
    bank, elevation, azimuth = attitude
    rotation = Rotation.from_euler("ZYX", [azimuth, elevation, bank])
    expected = np.asarray(position) + size * rotation.apply(viewer.GLYPH_VERTICES)
    got = viewer.aircraft_glyph(position, attitude, size)
    np.testing.assert_allclose(got, expected, atol=1e-9 * (1 + size))


def test_aircraft_glyph_flying_east_has_its_right_wing_south_and_its_fin_up():
    v = viewer.aircraft_glyph([0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2], 1.0)
    nose, port, starboard, _, fin_top, _ = v
    assert nose[1] > 0 and abs(nose[0]) < 1e-12 and abs(nose[2]) < 1e-12  # east
    assert starboard[0] < 0 < port[0]  # right wing to the south, left to the north
    assert fin_top[2] < 0  # NED: up is -z
    banked = viewer.aircraft_glyph([0.0, 0.0, 0.0], [np.pi / 2, 0.0, 0.0], 1.0)
    assert banked[2][2] > 0.5  # banked right by 90 deg: the right wing points down (+z)


# -- the page ---------------------------------------------------------------------------------
def test_page_embeds_plotly_and_fetches_nothing(short_run):
    page = viewer.viewer_html(short_run)
    assert "plotly.js v" in page[:20000]  # the library's own banner: the bundle is inline
    assert len(page) > 3_000_000
    assert re.search(r"<script[^>]*\bsrc\s*=", page) is None
    assert '<script src="http' not in page
    assert re.search(r"<link[^>]*\bhref\s*=\s*[\"']?https?:", page) is None


def test_page_data_describe_the_run(short_run):
    data = page_data(viewer.viewer_html(short_run, max_samples=300, n_glyphs=7))
    frames = data["frames"]
    assert frames["n"] <= 300 and frames["nverts"] == len(viewer.GLYPH_VERTICES)
    assert frames["t"][0] == short_run.t[0] and frames["t"][-1] == pytest.approx(short_run.t[-1])
    assert len(frames["gx"]) == frames["n"] * frames["nverts"]
    names = [trace.get("name") for trace in data["scene"]["data"]]
    for name in ("path", "start", "goal", "attitude", "vehicle", "workspace boundary",
                 "obstacle 0", "obstacle 1", "obstacle 2"):
        assert name in names, name
    assert names.index("vehicle") == data["vehicleTrace"]
    attitude = data["scene"]["data"][names.index("attitude")]
    assert len(attitude["facecolor"]) == 7 * len(viewer.GLYPH_FACES)
    # The scene's axes are east, north, down; the vehicle starts on the start position.
    marker = data["scene"]["data"][data["vehicleTrace"] + 1]
    start = short_run.scenario.start.position
    assert [array(marker[a])[0] for a in "xyz"] == [start[1], start[0], start[2]]
    zrange = data["scene"]["layout"]["scene"]["zaxis"]["range"]
    assert zrange[0] > zrange[1]  # z (down) drawn reversed: up on screen is -z
    plots = data["plots"]["data"]
    assert [plots[i]["name"] for i in data["markerTraces"]] == ["now"] * 7
    assert data["plots"]["layout"]["shapes"][0]["x0"] == short_run.t[0]


def test_readout_angles_are_wrapped(short_run):
    """The readout gives each angle in (-180, 180] deg: the bank passes -pi in the first
    second (-3.59 rad at t = 1 s), which must read as +154 deg, not -206."""
    assert short_run.attitudes[:, 0].min() < -np.pi  # the case is there
    frames = page_data(viewer.viewer_html(short_run, max_samples=300))["frames"]
    for i, degrees in enumerate(frames["attitude_deg"]):
        d = np.array(degrees, dtype=float)
        assert np.all((d > -180.0) & (d <= 180.0)), i
    t = np.array(frames["t"])
    k = int(np.argmin(np.abs(t - 1.0)))
    j = int(np.argmin(np.abs(short_run.t - t[k])))
    wrapped = np.degrees(np.angle(np.exp(1j * short_run.attitudes[j, 0])))
    assert frames["attitude_deg"][0][k] == pytest.approx(wrapped, abs=0.01)


def test_viewer_uses_the_figures_colours_and_units_on_every_axis(short_run):
    from dipolarnav import plotting
    from dipolarnav.figures import _style

    data = page_data(viewer.viewer_html(short_run, max_samples=300))
    traces = {tr.get("name"): tr for tr in data["scene"]["data"]}
    assert traces["path"]["line"]["color"] == _style.PATH
    assert traces["start"]["marker"]["color"] == _style.START
    assert traces["goal"]["marker"]["color"] == _style.GOAL
    for i in range(3):
        assert traces[f"obstacle {i}"]["colorscale"][0][1] == _style.obstacle_color(i)
    # ... the colours trajectory.png draws them in.
    from matplotlib.colors import to_hex

    fig = plotting.trajectory_figure(short_run)
    top = fig.axes[1]
    path = next(c for c in top.collections if c.get_gid() == "paths")
    assert to_hex(path.get_colors()[0]) == _style.PATH
    discs = {p.get_gid(): p for p in top.patches}
    assert to_hex(discs["obstacle 2"].get_facecolor(), keep_alpha=False) == _style.obstacle_color(2)
    plots = {tr["name"]: tr for tr in data["plots"]["data"] if tr["name"] != "now"}
    assert plots["V (potential)"]["line"]["color"] == _style.SERIES["V"]
    assert plots["w1 (bank rate)"]["line"]["color"] == _style.SERIES["w1"]
    scene = data["scene"]["layout"]["scene"]
    for axis in ("xaxis", "yaxis", "zaxis"):
        assert scene[axis]["title"]["text"].endswith("[units]"), axis
    layout = data["plots"]["layout"]
    titles = [layout[k]["title"]["text"] for k in sorted(layout) if re.fullmatch(r"[xy]axis\d*", k)
              and "title" in layout[k]]
    assert len(titles) == 5
    for title in titles:
        assert re.search(r"\[.+\]|\(dimensionless\)", title), title


def test_page_of_the_full_paper_run_is_a_few_megabytes(paper_run, tmp_path):
    traj = paper_run
    path = viewer.write_html(traj, tmp_path / "viewer.html")
    size = path.stat().st_size
    assert size < 6.5e6, size
    assert page_data(path.read_text())["frames"]["n"] <= 2000 < len(traj.t)


def test_page_escapes_the_scenario_name(short_run):
    scenario = short_run.scenario.replace(name="</script><b>x</b>")
    page = viewer.viewer_html(short_run, scenario)
    assert "</script><b>" not in page
    assert page_data(page)["frames"]["n"] > 0


def test_page_of_a_run_ending_in_nan_still_builds(short_run):
    # A diverged run's last state (or a collided run's last command) is not finite.
    states, commands = short_run.states.copy(), short_run.commands.copy()
    states[-1], commands[-1] = np.nan, np.nan
    broken = dataclasses.replace(short_run, states=states, commands=commands,
                                 metrics={**short_run.metrics, "min_clearance": float("nan")})
    page = viewer.viewer_html(broken)
    frames = page_data(page)["frames"]
    assert frames["x"][-1] is None and frames["values"][2][-1] is None
    assert frames["x"][0] == short_run.states[0, 0]
    assert "Minimum clearance n/a" in page


def test_options_are_checked(short_run):
    with pytest.raises(ValueError, match="view"):
        viewer.viewer_html(short_run, view="sideways")
    bare = dn.Trajectory(short_run.t, short_run.states, short_run.commands, short_run.potential,
                         short_run.clearance, short_run.nearest, short_run.yaw_rate,
                         short_run.status)
    with pytest.raises(ValueError, match="scenario"):
        viewer.viewer_html(bare)


# -- the command line -------------------------------------------------------------------------
def test_run_html_writes_the_viewer_and_view_rebuilds_it_exactly(tmp_path):
    proc = cli("run", "paper", "--duration", "5", "--out", "tmp", "--no-figures", "--html",
               cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr  # a timeout, as asked
    out = tmp_path / "tmp"
    assert "viewer.html" in proc.stdout
    page = (out / "viewer.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "plotly.js v" in page[:20000]
    again = cli("view", str(out), "--out", str(tmp_path / "again.html"))
    assert again.returncode == 0, again.stderr
    assert "again.html" in again.stdout
    assert (tmp_path / "again.html").read_text() == page
    default = cli("view", str(out))
    assert default.returncode == 0 and (out / "viewer.html").read_text() == page


@pytest.mark.parametrize("missing", RUN_FILES)
def test_view_of_an_incomplete_folder_is_one_line_and_exit_2(short_run, tmp_path, missing):
    folder = write_run_folder(short_run, tmp_path / "run")
    (folder / missing).unlink()
    proc = cli("view", str(folder))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("dipolarnav: error: ") and f"missing {missing}" in lines[0]
    assert "Traceback" not in proc.stderr and not (folder / "viewer.html").exists()


def test_view_errors_are_one_line(short_run, tmp_path):
    proc = cli("view", str(tmp_path / "nowhere"))
    assert proc.returncode == 2 and "no such folder" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    folder = write_run_folder(short_run, tmp_path / "run")
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    proc = cli("view", str(folder), "--out", str(blocker / "v.html"))
    assert proc.returncode == 2 and "cannot write" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_help_mentions_the_viewer():
    assert "--html" in cli("run", "--help").stdout
    view = cli("view", "--help")
    assert view.returncode == 0 and "--out" in view.stdout and "offline" in view.stdout


# -- one vehicle is a fleet of one ------------------------------------------------------------
def test_one_vehicle_and_a_fleet_of_one_share_the_world_views_cursor_and_page(short_run):
    """A single run and a fleet of one flying the same path in the same world go through the
    same code for the page, the world, the scene's axes and views and the plots' cursor."""
    from dipolarnav import Scenario, Vehicle

    sc = short_run.scenario
    n = len(short_run.t)
    one = Scenario(sc.world, [Vehicle(sc.start, sc.goal)], name=sc.name)
    fleet = dn.Trajectory(
        t=short_run.t, states=short_run.states[:, None], commands=short_run.commands[:, None],
        potential=short_run.potential[:, None], active=np.ones((n, 1), bool),
        separation=np.full(n, np.inf), separation_pair=np.full((n, 2), -1),
        status=(short_run.status,), vehicles=({"status": "timeout", "time_to_goal": None},),
        metrics={"message": "one", "collisions": []}, scenario=one)
    single, many = page_data(viewer.viewer_html(short_run)), page_data(viewer.viewer_html(fleet))
    assert viewer.write_html is not viewer.write_fleet_html  # ... but one dispatches to the other
    for name in ("obstacle 0", "obstacle 1", "obstacle 2", "workspace boundary"):
        a = next(tr for tr in single["scene"]["data"] if tr.get("name") == name)
        b = next(tr for tr in many["scene"]["data"] if tr.get("name") == name)
        assert a == b, name
    la, lb = single["scene"]["layout"], many["scene"]["layout"]
    assert la["scene"] == lb["scene"] and la["legend"] == lb["legend"]  # the same path box
    assert [b["args"] for b in la["updatemenus"][0]["buttons"]] == \
        [b["args"] for b in lb["updatemenus"][0]["buttons"]]
    cursor = single["plots"]["layout"]["shapes"][0]
    assert cursor == many["plots"]["layout"]["shapes"][0]
    assert (cursor["xref"], cursor["yref"], cursor["line"]["dash"]) == ("x", "paper", "dash")
    assert single["frames"]["t"][0] == many["frames"]["t"][0] == short_run.t[0]
    head, tail = viewer._SCRIPT.split("KIND")
    for page in (viewer.viewer_html(short_run), viewer.viewer_html(fleet)):
        assert head.rstrip() in page and tail.strip() in page
    with pytest.raises(DipolarNavError, match="carries its own"):
        viewer.viewer_html(fleet, sc)
