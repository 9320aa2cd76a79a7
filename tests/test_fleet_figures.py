"""The fleet's figures: every path, start, goal and heading where it belongs; collisions and
exits marked; the separation figure against the trajectory's data and metrics."""

from __future__ import annotations

import doctest
import importlib
import math

import numpy as np
import pytest
from _fleets import mixed_fleet, swap_fleet
from matplotlib.colors import to_hex

from dipolarnav import Status
from dipolarnav._errors import DipolarNavError
from dipolarnav.figures import _style
from dipolarnav.figures._fleet import (
    FLEET_FIGURES,
    LEGEND_VEHICLES,
    fleet_figures,
    paths_figure,
    save_fleet_figures,
    separation_figure,
)
from dipolarnav.figures._scene import collision_points, fleet_summary, vehicle_paths
from dipolarnav.fleet import antipodal, simulate_fleet
from dipolarnav.kinematics import heading


@pytest.fixture(scope="module")
def mixed():
    traj = simulate_fleet(mixed_fleet(), engine="reference")
    # What the tests below rely on: a collision between 0 and 1, 2 and 3 out by the boundary.
    assert traj.status[:2] == (Status.COLLIDED, Status.COLLIDED)
    assert traj.status[2:] == (Status.LEFT_WORKSPACE, Status.LEFT_WORKSPACE)
    assert [c[:2] for c in traj.metrics["collisions"]] == [[0, 1]]
    return traj


@pytest.fixture(scope="module")
def swap():
    return simulate_fleet(swap_fleet(4, 2.0), engine="reference")


@pytest.fixture(scope="module")
def mixed_figures(mixed):
    return fleet_figures(mixed)


def _flat_axes(fig):
    return [ax for ax in fig.axes if ax.name != "3d"]


def _by_gid(ax, gid):
    found = [a for a in ax.get_children() if a.get_gid() == gid]
    assert found, f"no artist {gid!r} in {ax.get_title()!r}"
    return found[0]


def _last_in_world(traj) -> np.ndarray:
    gone = ~traj.active
    return np.where(gone.any(axis=0), gone.argmax(axis=0), len(traj.t) - 1)


# -- paths ------------------------------------------------------------------------------------
def test_fleet_figures_are_the_two_named_figures(mixed_figures):
    assert tuple(mixed_figures) == FLEET_FIGURES == ("paths", "separation")
    paths = mixed_figures["paths"]
    assert [ax.name for ax in paths.axes] == ["3d", "rectilinear", "rectilinear"]


def test_each_vehicle_has_its_own_colour_and_its_path_ends_where_it_left(mixed, mixed_figures):
    colors = _style.vehicle_colors(mixed.n)
    last = _last_in_world(mixed)
    for ax, (h, v) in zip(_flat_axes(mixed_figures["paths"]), ((1, 0), (0, 2)), strict=True):
        lines = _by_gid(ax, "paths")
        segments = lines.get_segments()
        assert len(segments) == mixed.n
        assert [to_hex(c) for c in lines.get_colors()] == list(colors)
        for i, seg in enumerate(segments):
            np.testing.assert_allclose(seg[0], mixed.positions[0, i, [h, v]])
            np.testing.assert_allclose(seg[-1], mixed.positions[last[i], i, [h, v]])


def test_starts_goals_and_goal_headings_are_drawn_at_every_vehicle(mixed, mixed_figures):
    sc = mixed.scenario
    starts = np.array([v.start.position for v in sc.vehicles])
    goals = np.array([v.goal.position for v in sc.vehicles])
    heads = np.array([heading(v.goal.attitude) for v in sc.vehicles])
    colors = list(_style.vehicle_colors(mixed.n))
    top, side = _flat_axes(mixed_figures["paths"])
    for ax, (h, v) in ((top, (1, 0)), (side, (0, 2))):
        np.testing.assert_allclose(_by_gid(ax, "starts").get_offsets(), starts[:, [h, v]])
        np.testing.assert_allclose(_by_gid(ax, "goals").get_offsets(), goals[:, [h, v]])
        assert [to_hex(c) for c in _by_gid(ax, "starts").get_facecolors()] == colors
        arrows = _by_gid(ax, "goal headings")
        np.testing.assert_allclose(arrows.get_offsets(), goals[:, [h, v]])
        uv = np.column_stack([arrows.U, arrows.V])
        # Along the goal heading seen in that plane, all of one length.
        scale = np.linalg.norm(uv[0]) / np.linalg.norm(heads[0, [h, v]])
        np.testing.assert_allclose(uv, heads[:, [h, v]] * scale, atol=1e-9)
    # The top view is a map: north up, east to the right; the side view has up (-z) up.
    assert not top.yaxis_inverted() and side.yaxis_inverted()


def test_the_collision_is_marked_between_the_pair_and_labelled_beside_it(mixed, mixed_figures):
    (i, j, t, point), = collision_points(mixed)
    last = _last_in_world(mixed)
    assert (i, j) == (0, 1) and t == mixed.metrics["collisions"][0][2]
    np.testing.assert_allclose(point, (mixed.positions[last[0], 0] + mixed.positions[last[1], 1]) / 2)
    # Touching: the two centres are about r_0 + r_1 apart, the mark is between them.
    gap = np.linalg.norm(mixed.positions[last[0], 0] - mixed.positions[last[1], 1]) - 2.0
    assert gap < 0.5
    for ax, (h, v) in zip(_flat_axes(mixed_figures["paths"]), ((1, 0), (0, 2)), strict=True):
        np.testing.assert_allclose(_by_gid(ax, "collisions").get_offsets(), [point[[h, v]]])
        label = _by_gid(ax, "collision 0-1")
        assert label.get_text() == "0-1"
        assert math.hypot(*label.xyann) >= 9  # beside the mark, not on it


def test_vehicles_that_left_by_the_boundary_are_marked_in_their_colour(mixed, mixed_figures):
    last = _last_in_world(mixed)
    colors = _style.vehicle_colors(mixed.n)
    top = _flat_axes(mixed_figures["paths"])[0]
    exits = _by_gid(top, "exits")
    np.testing.assert_allclose(exits.get_offsets(), [mixed.positions[last[k], k, [1, 0]]
                                                     for k in (2, 3)])
    assert [to_hex(c) for c in exits.get_facecolors()] == [colors[2], colors[3]]
    assert not mixed.active[-1, 2] and not mixed.active[-1, 3]


def test_obstacles_and_the_boundary_are_drawn_and_the_obstacle_numbered(mixed, mixed_figures):
    fig = mixed_figures["paths"]
    o = mixed.scenario.world.obstacles[0]
    for ax, (h, v) in zip(_flat_axes(fig), ((1, 0), (0, 2)), strict=True):
        disc = _by_gid(ax, "obstacle 0")
        assert disc.center == pytest.approx((o.center[h], o.center[v]))
        assert disc.radius == o.radius
        assert _by_gid(ax, "workspace boundary").radius == mixed.scenario.world.radius
        assert _by_gid(ax, "obstacle 0 label").get_text() == "0"
    gids = {a.get_gid() for a in fig.axes[0].get_children()}
    assert {"workspace boundary", "obstacle 0", "paths", "starts", "goals", "collisions",
            "exits"} <= gids


def test_a_small_fleet_names_each_vehicle_and_its_status(mixed, mixed_figures):
    legends = mixed_figures["paths"].legends
    assert len(legends) == 2
    names = [t.get_text() for t in legends[1].get_texts()]
    assert names == ["0: collided (vehicle 1)", "1: collided (vehicle 0)",
                     "2: left_workspace (boundary)", "3: left_workspace (boundary)"]
    title = mixed_figures["paths"].get_suptitle()
    assert title.startswith("mixed: 4 vehicles, collision: ") and "1 collision," in title
    assert fleet_summary(mixed) in title


def test_a_large_fleet_stays_light_one_collection_no_vehicle_legend():
    traj = simulate_fleet(antipodal(200, 60.0, sensing_radius=3.0, duration=0.03,
                                    name="big"), engine="reference")
    fig = paths_figure(traj)
    assert len(fig.legends) == 1  # the markers' legend only
    top = _flat_axes(fig)[0]
    lines = _by_gid(top, "paths")
    assert len(lines.get_segments()) == 200
    assert len({to_hex(c) for c in lines.get_colors()}) == 200
    assert lines.get_linewidths()[0] < 0.5  # thin lines for hundreds of vehicles
    # Each path decimated to a bounded number of points, its ends kept.
    long = np.repeat(traj.positions, 500, axis=0)[:, :5]
    fake = type("Fake", (), {"positions": long, "active": np.ones(long.shape[:2], bool)})
    for path, i in zip(vehicle_paths(fake, max_points=100), range(5), strict=True):
        assert len(path) <= 101
        np.testing.assert_array_equal(path[-1], long[-1, i])


def test_vehicle_colors_are_distinct_and_start_with_the_run_palette():
    assert _style.vehicle_colors(4) == _style.RUNS[:4]
    for n in (11, 64, 500):
        colors = _style.vehicle_colors(n)
        assert len(colors) == n == len(set(colors))
        assert all(c.startswith("#") and len(c) == 7 for c in colors)
    assert _style.vehicle_colors(64) == _style.vehicle_colors(64)


def test_one_vehicle_and_its_fleet_of_one_draw_the_same_trajectory_figure():
    """A single vehicle's run is the fleet of one: the same states, as a fleet's run of
    one vehicle, give the same three panels (every artist by id, its data and colours) and
    the same legend; only the title says which kind of run it is."""
    import dipolarnav as dn
    from dipolarnav import Scenario, Vehicle, plotting

    single = dn.simulate(dn.scenarios.paper(), duration=8.0)
    sc = single.scenario
    fleet = Scenario(sc.world, [Vehicle(sc.start, sc.goal)], name=sc.name)
    n = len(single.t)
    one = dn.Trajectory(single.t, single.states[:, None], single.commands[:, None],
                        single.potential[:, None], status=(single.status,), scenario=fleet,
                        active=np.ones((n, 1), bool), separation=np.full(n, np.nan),
                        separation_pair=np.full((n, 2), -1),
                        vehicles=({"status": single.status.value, "contact": None},))
    figures = [plotting.trajectory_figure(single), paths_figure(one)]

    def drawn(fig):
        out = []
        for ax in fig.axes:
            for a in ax.get_children():
                gid = a.get_gid()
                if gid is None:
                    continue
                data = [np.asarray(x, float).round(9).tolist() for x in (
                    [getattr(a, "get_offsets", list)()] + list(getattr(a, "get_segments", list)())
                    + [getattr(a, "get_facecolors", list)()])]
                out.append((ax.get_title(), gid, data, getattr(a, "get_text", str)()))
        return out, [t.get_text() for t in fig.legends[0].get_texts()], len(fig.legends)

    a, b = (drawn(fig) for fig in figures)
    assert a == b
    gids = {d[1] for d in a[0]}
    assert {"paths", "starts", "goals", "start headings", "goal headings", "final headings",
            "workspace boundary", "obstacle 0", "obstacle 0 label"} <= gids
    assert len(a[0]) > 20 and all(d[2][1] for d in a[0] if d[1] == "paths")  # segments
    assert figures[0].get_suptitle() == f"paper: {single.message}"
    assert figures[1].get_suptitle().startswith("paper: 1 vehicle, ")


# -- separation -------------------------------------------------------------------------------
def test_separation_is_the_trajectorys_with_the_minimum_of_its_metrics(mixed, mixed_figures):
    fig = mixed_figures["separation"]
    ax = next(a for a in fig.axes if a.get_gid() == "separation")
    line = _by_gid(ax, "separation")
    np.testing.assert_array_equal(line.get_xdata(), mixed.t)
    expected = np.where(np.isfinite(mixed.separation), mixed.separation, np.nan)
    np.testing.assert_array_equal(line.get_ydata(), expected)
    m = mixed.metrics
    x, y = _by_gid(ax, "minimum").get_data()
    assert (x[0], y[0]) == (m["min_separation_time"], m["min_separation"])
    note = _by_gid(ax, "minimum label").get_text()
    i, j = m["min_separation_pair"]
    assert f"vehicles {i} and {j}" in note and f"{m['min_separation']:.3g}" in note
    # At contact the minimum is at (or just below) zero, on the contact line.
    assert _by_gid(ax, "contact").get_ydata()[0] == 0.0
    assert m["min_separation"] <= 0.05
    cx, cy = _by_gid(ax, "collisions").get_data()
    assert list(cx) == [c[2] for c in m["collisions"]] and list(cy) == [0.0]
    assert "0-1" in [t.get_text() for t in ax.texts]


def test_the_sensing_line_is_the_sensing_radius_minus_the_pairs_radii(mixed, mixed_figures):
    ax = mixed_figures["separation"].axes[0]
    sensing = np.asarray(_by_gid(ax, "sensing").get_ydata())
    # Every radius is 1: one sensing gap for every pair, drawn at every sample.
    np.testing.assert_allclose(sensing, 10.0 - 1.0 - 1.0)
    # The separation is among pairs within d_s: below that line, broken where none is.
    gap = np.asarray(_by_gid(ax, "separation").get_ydata())
    assert np.nanmax(gap) < 8.0 and np.isnan(gap).any()


def test_vehicle_counts_follow_the_exits_and_arrivals(mixed, mixed_figures):
    ax = next(a for a in mixed_figures["separation"].axes if a.get_gid() == "counts")
    in_world, reached = (np.asarray(ln.get_ydata()) for ln in ax.get_lines()[:2])
    np.testing.assert_array_equal(in_world, mixed.active.sum(axis=1))
    first = [v["time_to_goal"] for v in mixed.vehicles]
    assert reached[-1] == sum(f is not None for f in first)


def test_a_near_miss_gets_a_symlog_axis_with_contact_in_view(mixed, mixed_figures):
    """Before contact the gap of 0 and 1 fell to 0.0174, below a hundredth of the sensing
    gap 8: linear up to 0.01, log above, so that the last decades of the approach show."""
    gap = mixed.separation[np.isfinite(mixed.separation)]
    assert 0.01 < gap[gap > 0].min() < 0.08
    ax = mixed_figures["separation"].axes[0]
    assert ax.get_yscale() == "symlog"
    assert ax.get_yaxis().get_transform().linthresh == 0.01
    low, high = ax.get_ylim()
    assert low < mixed.metrics["min_separation"] < 0.0 < 8.0 < high


def test_a_comfortable_swap_keeps_a_linear_axis(swap):
    assert swap.metrics["min_separation"] > 0.08  # 11.1
    ax = separation_figure(swap).axes[0]
    assert ax.get_yscale() == "linear"
    assert ax.get_ylim()[0] < 0.0 < 18.0 < ax.get_ylim()[1]


def test_one_vehicle_has_no_separation_and_says_so():
    traj = simulate_fleet(swap_fleet(1, 0.5), engine="reference")
    ax = separation_figure(traj).axes[0]
    assert "no two vehicles in the world within the sensing radius" in " ".join(
        t.get_text() for t in ax.texts)
    assert not [a for a in ax.get_children() if a.get_gid() == "minimum"]
    assert paths_figure(traj).legends[0] is not None


# -- files ------------------------------------------------------------------------------------
def test_saved_in_every_format(swap, tmp_path):
    written = save_fleet_figures(swap, tmp_path / "figs", dpi=50, formats=("png", "pdf", "svg"))
    assert [p.name for p in written] == ["paths.png", "paths.pdf", "paths.svg",
                                         "separation.png", "separation.pdf", "separation.svg"]
    heads = {".png": b"\x89PNG", ".pdf": b"%PDF", ".svg": b"<?xml"}
    for p in written:
        assert p.read_bytes()[:5].startswith(heads[p.suffix])
    assert save_fleet_figures(swap, tmp_path, formats="svg") == [tmp_path / "paths.svg",
                                                                   tmp_path / "separation.svg"]


def test_plot_method_returns_the_figures_and_writes_them(swap, tmp_path):
    figures = swap.plot(tmp_path)
    assert set(figures) == set(FLEET_FIGURES)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paths.png", "separation.png"]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"formats": ("png", "jpg")}, "formats: each must be one of png, pdf, svg, got 'jpg'"),
    ({"formats": ()}, "formats: give at least one"),
    ({"dpi": 0}, "dpi: must be a positive integer"),
    ({"dpi": 72.5}, "dpi: must be a positive integer"),
])
def test_bad_save_options_are_one_line_naming_the_key(swap, tmp_path, kwargs, match):
    with pytest.raises(DipolarNavError, match=match):
        save_fleet_figures(swap, tmp_path, **kwargs)
    assert not list(tmp_path.iterdir())


def test_not_a_fleet_trajectory_is_refused():
    with pytest.raises(DipolarNavError, match="expected a fleet's Trajectory"):
        fleet_figures(object())
    assert LEGEND_VEHICLES >= 8


@pytest.mark.parametrize("name", ["dipolarnav.figures._fleet"])
def test_docstring_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
