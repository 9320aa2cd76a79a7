"""The figures a run writes: what each panel shows, checked on the drawn artists."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from matplotlib.patches import Circle

import dipolarnav as dn
from dipolarnav import plotting, viewer
from dipolarnav._errors import DipolarNavError
from dipolarnav.kinematics import heading


@pytest.fixture(scope="module")
def paper_run():
    return dn.simulate(dn.scenarios.paper())


@pytest.fixture(scope="module")
def crowded_run():
    """A random world of 19 obstacles: enough for labels to collide if nothing moves them."""
    sc = dn.worlds.random_scenario(3, n_obstacles=19)
    return dn.simulate(sc.replace(duration=20.0))


def _axes(fig, gid):
    return next(ax for ax in fig.axes if ax.get_gid() == gid)


def _line_data(ax):
    """(t, y) of the first data line (not the axhlines) of an axes."""
    line = next(ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2)
    return np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)


# -- history.png ------------------------------------------------------------------------------
def test_history_shows_the_readme_findings(paper_run):
    """The bank settles near -0.9 rad, not on the goal's 0, and the heading is still 33 deg
    off at arrival: both are in the plotted data, against the goal values drawn beside them."""
    fig = plotting.history_figure(paper_run)
    assert [ax.get_gid() for ax in fig.axes] == ["distance", "heading error", "bank",
                                                 "elevation", "azimuth", "u"]
    t, bank = _line_data(_axes(fig, "bank"))
    late = t > 100.0
    assert np.all((bank[late] > -1.0) & (bank[late] < -0.8))
    goal_lines = [ln for ln in _axes(fig, "bank").get_lines() if ln.get_label() == "goal"]
    assert len(goal_lines) == 1 and np.all(np.asarray(goal_lines[0].get_ydata()) == 0.0)
    t, err = _line_data(_axes(fig, "heading error"))
    assert err[-1] == pytest.approx(np.degrees(paper_run.metrics["final_heading_error"]))
    assert 32.5 < err[-1] < 33.5
    texts = [x.get_text() for x in _axes(fig, "heading error").texts]
    assert "33.1 deg" in texts
    t, dist = _line_data(_axes(fig, "distance"))
    assert dist[-1] == pytest.approx(paper_run.metrics["final_position_error"])
    assert _axes(fig, "distance").get_yscale() == "log"


def test_history_wraps_the_angles_and_shows_the_first_seconds(paper_run):
    fig = plotting.history_figure(paper_run)
    for gid in ("bank", "elevation", "azimuth"):
        _, y = _line_data(_axes(fig, gid))
        finite = y[np.isfinite(y)]
        assert np.all((finite > -np.pi - 1e-12) & (finite <= np.pi + 1e-12)), gid
        assert np.nanmax(np.abs(np.diff(y))) < np.pi  # broken at the wraps, no vertical lines
    ax = _axes(fig, "bank")
    assert ax.get_xscale() == "symlog"
    fig.canvas.draw()
    # The first second takes a real share of the width (on a linear axis: 1/175 of it).
    x0, x1 = ax.transData.transform([(0.0, 0.0), (1.0, 0.0)])[:, 0]
    assert (x1 - x0) / ax.bbox.width > 0.3
    _, u = _line_data(_axes(fig, "u"))
    assert _axes(fig, "u").get_yscale() == "symlog" and u[-1] == paper_run.commands[-1, 0]


def test_history_compares_several_runs_with_a_legend(paper_run):
    classic = dn.simulate(dn.scenarios.paper().replace(field_kind="classic", duration=20.0))
    fig = plotting.history_figure([paper_run, classic], labels=["dipolar", "classic"])
    legend = fig.legends[0]
    names = [t.get_text() for t in legend.get_texts()]
    assert names[:2] == ["dipolar", "classic"] and "goal value" in names
    colours = [ln.get_color() for ln in _axes(fig, "bank").get_lines()
               if ln.get_label() in ("dipolar", "classic")]
    assert len(set(colours)) == 2
    assert _axes(fig, "bank").get_xlim()[1] == pytest.approx(paper_run.t[-1])
    with pytest.raises(DipolarNavError, match="labels: 1 given for 2 trajectories"):
        plotting.history_figure([paper_run, classic], labels=["one"])
    with pytest.raises(DipolarNavError, match="no trajectories"):
        plotting.history_figure([])


def test_heading_errors_end_on_the_final_heading_error(paper_run):
    err = plotting.heading_errors(paper_run)
    assert err[-1] == pytest.approx(paper_run.metrics["final_heading_error"], abs=1e-12)
    h0 = heading(paper_run.attitudes[0]) @ heading(paper_run.scenario.goal.attitude)
    assert err[0] == pytest.approx(np.arccos(h0))


# -- trajectory.png ---------------------------------------------------------------------------
def test_whole_world_panel_draws_and_spans_the_workspace(paper_run):
    fig = plotting.trajectory_figure(paper_run)
    world = fig.axes[0]
    radius = paper_run.scenario.world.radius
    assert world.name == "3d"
    assert any(c.get_gid() == "workspace boundary" for c in world.collections)
    for lo, hi in (world.get_xlim(), sorted(world.get_ylim()), sorted(world.get_zlim())):
        assert lo <= -radius and hi >= radius
        assert hi - lo < 2.3 * radius  # and not much more


def test_flat_views_are_2d_maps_that_fill_their_place(paper_run):
    fig = plotting.trajectory_figure(paper_run)
    top, side = fig.axes[1:]
    assert top.name == side.name == "rectilinear"
    # Top: north up, east right (as the field figure on z = c); side: z (down) drawn down.
    assert (top.get_xlabel(), top.get_ylabel()) == ("y (east)", "x (north)")
    assert not top.yaxis_inverted() and not top.xaxis_inverted()
    assert (side.get_xlabel(), side.get_ylabel()) == ("x (north)", "z (down)")
    assert side.yaxis_inverted()
    fig.canvas.draw()
    for ax in (top, side):
        # Equal scales, and the box fills its third of the figure (datalim gives way, not it).
        (x0, y0), (x1, y1) = ax.transData.transform([(0.0, 0.0), (1.0, 1.0)])
        assert abs(x1 - x0) == pytest.approx(abs(y1 - y0), rel=1e-2)
        assert ax.bbox.width > 0.25 * fig.bbox.width and ax.bbox.height > 0.7 * fig.bbox.height
    # The path is drawn where it is: start at (east 90, north -9), seen from above.
    start = paper_run.scenario.start.position
    starts = next(c for c in top.collections if c.get_gid() == "starts")
    assert tuple(starts.get_offsets()[0]) == (start[1], start[0])
    path = next(c for c in top.collections if c.get_gid() == "paths").get_segments()[0]
    assert tuple(path[0]) == (start[1], start[0])
    np.testing.assert_array_equal(path, paper_run.positions[:, [1, 0]])  # every sample
    obstacle = next(p for p in top.patches if isinstance(p, Circle) and p.get_gid() == "obstacle 1")
    assert obstacle.center == (8.0, -26.0) and obstacle.radius == 7.0


def test_heading_marks_are_in_the_legend(paper_run):
    fig = plotting.trajectory_figure(paper_run)
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    for name in ("path", "start", "goal", "start heading", "goal heading", "final heading",
                 "workspace boundary"):
        assert name in names


def test_obstacle_labels_do_not_overlap(crowded_run):
    fig = plotting.trajectory_figure(crowded_run)
    renderer = fig.canvas.get_renderer()
    fig.canvas.draw()
    for ax in fig.axes:
        boxes = []
        for text in ax.texts:
            if text.get_gid() and text.get_gid().endswith("label"):
                anchor = ax.transData.transform(text.xy)
                if ax.bbox.contains(*anchor):
                    boxes.append((text.get_gid(), text.get_window_extent(renderer)))
        if ax is fig.axes[0]:
            assert len(boxes) == 19
        for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
            assert not ba.overlaps(bb), (ax.get_title(), a, b)


# -- save_figures and the formats -------------------------------------------------------------
@pytest.mark.parametrize(("image_format", "magic"),
                         [("png", b"\x89PNG"), ("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_save_figures_writes_every_run_figure_in_the_format(tmp_path, image_format, magic):
    traj = dn.simulate(dn.scenarios.paper(), duration=3.0)
    paths = plotting.save_figures(traj, tmp_path, image_format=image_format)
    assert list(paths) == ["trajectory", "history", "rates", "potential"]
    for name, path in paths.items():
        assert path == tmp_path / f"{name}.{image_format}"
        assert path.read_bytes()[:len(magic)] == magic
    with pytest.raises(DipolarNavError, match="image format must be one of png, pdf, svg"):
        plotting.save_figures(traj, tmp_path, image_format="jpeg")


def test_run_format_writes_every_figure_as_asked(tmp_path):
    import subprocess
    import sys

    def run(*args):
        return subprocess.run([sys.executable, "-m", "dipolarnav", "run", "paper", "--duration",
                               "2", "--quiet", *args], capture_output=True, text=True, timeout=300)

    proc = run("--out", str(tmp_path / "svg"), "--format", "svg")
    assert proc.returncode == 1, proc.stderr  # a timeout: not reached
    written = sorted(p.name for p in (tmp_path / "svg").iterdir())
    assert [n for n in written if n.endswith(".svg")] == [f"{n}.svg" for n in sorted(
        plotting.RUN_FIGURES)]
    assert not any(n.endswith(".png") for n in written)
    proc = run("--out", str(tmp_path / "png"))
    assert sorted(p.name for p in (tmp_path / "png").glob("*.png")) == sorted(
        f"{n}.png" for n in plotting.RUN_FIGURES)
    proc = run("--out", str(tmp_path / "bad"), "--format", "jpeg")
    assert proc.returncode == 2 and "invalid choice: 'jpeg'" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) <= 2


def test_figures_of_a_run_ending_in_nan_or_at_its_start_still_build(tmp_path):
    import dataclasses

    traj = dn.simulate(dn.scenarios.paper(), duration=2.0)
    states, commands = traj.states.copy(), traj.commands.copy()
    states[-1], commands[-1] = np.nan, np.nan
    broken = dataclasses.replace(traj, states=states, commands=commands)
    at_goal = dn.simulate(dn.scenarios.paper().replace(start=dn.scenarios.paper().goal))
    for run in (broken, at_goal):
        paths = plotting.save_figures(run, tmp_path)
        assert all(p.stat().st_size > 0 for p in paths.values())
    fig = plotting.history_figure(at_goal)
    assert len(at_goal.t) == 1 and fig.axes[0].get_xlim()[1] > fig.axes[0].get_xlim()[0]


def test_top_views_of_trajectory_and_field_figures_agree(paper_run):
    """The same obstacle sits at the same place on screen, relative to the goal, in the top
    view of trajectory.png and in ``dipolarnav field`` on a plane z = c."""
    top = plotting.trajectory_figure(paper_run).axes[1]
    field = plotting.field_figure(paper_run.scenario, "z=7", resolution=30).axes[0]
    for ax in (top, field):
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("y (east)", "x (north)")
        assert (ax.xaxis_inverted(), ax.yaxis_inverted()) == (False, False)

    def offset(ax):
        disc = next(p for p in ax.patches if p.get_gid() == "obstacle 1")
        return np.sign(np.subtract(ax.transData.transform(disc.center),
                                   ax.transData.transform((0.0, 0.0))))  # the goal

    assert offset(top).tolist() == offset(field).tolist() == [1.0, -1.0]  # right, below


def test_one_vehicles_figures_of_a_fleets_run_say_what_to_draw(tmp_path):
    """A fleet's run given to a figure of one vehicle's: one line naming the function and
    what to draw instead (it was 'trajectories[0]: expected a Trajectory, got ndarray': the
    fleet's run taken as a list of runs); its vehicles' views draw."""
    fleet = dn.simulate(dn.fleet.antipodal(3, 20.0, duration=1.0), progress=False)
    calls = {"history_figure": lambda: plotting.history_figure(fleet),
             "trajectories[1]": lambda: plotting.history_figure([fleet.vehicle(0), fleet]),
             "rates_figure": lambda: plotting.rates_figure(fleet),
             "potential_figure": lambda: plotting.potential_figure(fleet),
             "run_figures": lambda: plotting.run_figures(fleet),
             "save_figures": lambda: plotting.save_figures(fleet, tmp_path / "f"),
             "heading_errors": lambda: plotting.heading_errors(fleet),
             "scene_figure": lambda: viewer.scene_figure(fleet),
             "plots_figure": lambda: viewer.plots_figure(fleet)}
    for what, call in calls.items():
        with pytest.raises(dn.DipolarNavError) as err:
            call()
        assert str(err.value) == (f"{what}: draws one vehicle's run, got a fleet's of 3; draw "
                                  f"one of its vehicles (traj.vehicle(i)) or the fleet's "
                                  f"figures (traj.plot())")
    assert not (tmp_path / "f").exists()
    assert plotting.history_figure(fleet.vehicle(2)).axes
    assert viewer.plots_figure(fleet.vehicle(2)).data
