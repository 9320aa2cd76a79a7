"""Pictures of the field: the plane, the sampled grid, what the figure draws, the command."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.contour import ContourSet
from matplotlib.patches import Circle

import dipolarnav as dn
from dipolarnav import DipolarNavError
from dipolarnav.plotting import ANCHOR_LEVELS, Plane, default_levels, field_figure, field_slice

ROOT = Path(__file__).resolve().parents[1]


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dipolarnav", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def paper():
    return dn.scenarios.paper()


def _by_gid(ax, gid):
    return [a for a in ax.get_children() if a.get_gid() == gid]


# -- the plane -------------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "axis", "offset"),
                         [("z=0", "z", 0.0), ("x=5", "x", 5.0), ("y=-3.5", "y", -3.5),
                          (" Z = 2e1 ", "z", 20.0)])
def test_plane_parses(text, axis, offset):
    plane = Plane.parse(text)
    assert (plane.axis, plane.offset) == (axis, offset)
    assert plane.axis not in plane.in_plane and len(set(plane.in_plane)) == 2
    assert Plane.of((axis, offset)) == plane == Plane.of(plane)


@pytest.mark.parametrize(("text", "expected"),
                         [("w=1", "unknown axis 'w'"), ("z=abc", "'abc' is not a number"),
                          ("z", "expected AXIS=VALUE"), ("z=nan", "must be finite"),
                          ("x=inf", "must be finite")])
def test_bad_plane_text_raises_one_line(text, expected):
    with pytest.raises(DipolarNavError, match=re.escape(expected)) as info:
        Plane.parse(text)
    assert "\n" not in str(info.value)


def test_plane_that_misses_the_workspace_raises(paper):
    Plane("z", 148.9).check(paper)
    for offset in (149.0, 500.0, -149.0):
        with pytest.raises(DipolarNavError, match="misses the workspace"):
            field_slice(paper, ("z", offset), resolution=5)


# -- the sampled grid ------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["x=5", "y=-3.5", "z=0", "z=23"])
def test_grid_points_lie_on_the_plane_and_values_agree_with_the_field(paper, text):
    s = field_slice(paper, text, resolution=31)
    field = paper.field()
    plane = Plane.parse(text)
    ia, ib = plane.in_plane_index
    assert np.all(s.points[..., plane.index] == plane.offset)
    assert np.array_equal(s.points[0, :, ia], s.a) and np.array_equal(s.points[:, 0, ib], s.b)
    # Free exactly where the world says so; NaN elsewhere.
    d = paper.world.distances(s.points.reshape(-1, 3), paper.vehicle_radius).min(axis=1)
    assert np.array_equal(s.free.ravel(), d > 0)
    assert np.all(np.isnan(s.value[~s.free])) and np.all(np.isfinite(s.value[s.free]))
    rng = np.random.default_rng(1)
    rows, cols = np.nonzero(s.free)
    for k in rng.choice(len(rows), 20, replace=False):
        j, i = rows[k], cols[k]
        p = np.zeros(3)
        p[plane.index], p[ia], p[ib] = plane.offset, s.a[i], s.b[j]
        assert s.value[j, i] == pytest.approx(float(field.value(p)), rel=1e-12, abs=1e-300)
        g = -field.gradient(p)[[ia, ib]]
        np.testing.assert_allclose(s.direction[j, i], g / np.linalg.norm(g), rtol=1e-9,
                                   atol=1e-12)
        assert s.slope[j, i] == pytest.approx(np.linalg.norm(g), rel=1e-12)


def test_default_levels_are_round_inside_the_range_and_include_the_anchors():
    rng = np.random.default_rng(3)
    values = rng.beta(0.3, 2.0, 5000)
    levels = default_levels(values, 14)
    assert 1 <= len(levels) <= 14 and np.all(np.diff(levels) > 0)
    assert values.min() < levels[0] and levels[-1] < values.max()
    assert {a for a in ANCHOR_LEVELS if values.min() < a < values.max()} <= set(levels)
    # Values crowded against 1 still get levels there (1 - 1e-k), spaced by area.
    near_one = 1 - 10.0 ** -rng.uniform(2, 12, 5000)
    levels = default_levels(near_one, 10)
    assert len(levels) >= 8 and np.all((levels > near_one.min()) & (levels < 1))
    share = np.searchsorted(np.sort(near_one), levels) / near_one.size
    assert np.max(np.diff(np.concatenate([[0], share, [1]]))) < 0.35


# -- the figure --------------------------------------------------------------------------------
def _sections(ax):
    return {c.get_gid(): c for c in ax.patches if isinstance(c, Circle)}


@pytest.mark.parametrize(("text", "cut", "grown_only"),
                         [("z=23", {0}, set()), ("y=8", {1}, set()), ("z=0", set(), {1}),
                          ("x=-81", {2}, set())])
def test_figure_draws_levels_streamlines_and_the_sections_the_plane_cuts(paper, text, cut,
                                                                         grown_only):
    fig = field_figure(paper, text, resolution=60, levels=10)
    ax = fig.axes[0]
    plane = Plane.parse(text)
    ih, iv, _ = plane.screen  # drawn across, drawn up (or down)
    contours = [c for c in ax.collections if isinstance(c, ContourSet)]
    assert {c.get_gid() for c in contours} == {"level sets", "level lines"}
    filled = next(c for c in contours if c.get_gid() == "level sets")
    assert filled.filled and filled.levels[0] == 0.0 and filled.levels[-1] == 1.0
    streams = [c for c in ax.collections if isinstance(c, LineCollection)
               and c.get_gid() == "streamlines"]
    assert len(streams) == 1 and len(streams[0].get_segments()) > 30
    sections = _sections(ax)
    drawn = {int(g.split()[1]) for g in sections if re.fullmatch(r"obstacle \d+", g)}
    assert drawn == cut
    grown = {int(g.split()[1]) for g in sections if re.fullmatch(r"obstacle \d+ grown", g)}
    assert grown == cut | grown_only
    for i in grown:
        o = paper.world.obstacles[i]
        d = o.center[plane.index] - plane.offset
        circle = sections[f"obstacle {i} grown"]
        assert circle.center == pytest.approx((o.center[ih], o.center[iv]))
        assert circle.radius == pytest.approx(math.sqrt((o.radius + 1.0) ** 2 - d**2))
        if i in cut:
            assert sections[f"obstacle {i}"].radius == pytest.approx(math.sqrt(o.radius**2 - d**2))
    boundary = sections["workspace boundary"]
    assert boundary.radius == pytest.approx(math.sqrt(150.0**2 - plane.offset**2))
    assert ax.get_xlabel().startswith("xyz"[ih])
    assert ax.get_ylabel().startswith("xyz"[iv])
    assert f"{plane.axis} = {plane.offset:g}" in ax.get_title()
    assert _by_gid(ax, "goal") and _by_gid(ax, "dipole n")


def test_contour_lines_lie_on_their_level_sets(paper):
    """Independent check of what is drawn: V, evaluated afresh at the vertices of each drawn
    level line, lies within the range of V over the grid cell holding the vertex (the line is
    the grid's linear interpolation), and is close to the line's level where V is smooth."""
    field = paper.field()
    fig = field_figure(paper, "y=-3.5", resolution=150, levels=[0.05, 0.1, 0.2, 0.5])
    s = fig.field_slice
    lines = next(c for c in fig.axes[0].collections if c.get_gid() == "level lines")
    h = s.a[1] - s.a[0]
    checked = 0
    for level, segs in zip(lines.levels, lines.allsegs, strict=True):
        pts = np.concatenate(segs)
        p = np.column_stack([pts[:, 0], np.full(len(pts), -3.5), pts[:, 1]])  # the (x, z) plane
        v = field.value(p)
        i = np.clip(np.floor((pts[:, 0] - s.a[0]) / h).astype(int), 0, len(s.a) - 2)
        j = np.clip(np.floor((pts[:, 1] - s.b[0]) / h).astype(int), 0, len(s.b) - 2)
        corners = np.stack([s.value[j, i], s.value[j, i + 1], s.value[j + 1, i],
                            s.value[j + 1, i + 1]])
        inner = np.all(np.isfinite(corners), axis=0)  # cells away from the masked points
        corners, v = corners[:, inner], v[inner]
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        assert np.all((lo <= level) & (level <= hi))
        slack = 0.05 * (hi - lo) + 1e-12
        assert np.mean((v >= lo - slack) & (v <= hi + slack)) > 0.99, level
        smooth = (hi - lo) < 0.05 * level
        assert np.all(np.abs(v[smooth] - level) < 0.05 * level)
        checked += len(v)
    assert checked > 500


@pytest.mark.parametrize("text", ["z=0", "y=-3.5"])
def test_streamlines_run_along_minus_grad_v_in_free_space(paper, text):
    fig = field_figure(paper, text, resolution=80)
    field = paper.field()
    plane = fig.field_slice.plane
    ih, iv, _ = plane.screen  # the drawn coordinates: across, up (or down)
    stream = next(c for c in fig.axes[0].collections if c.get_gid() == "streamlines")
    lines = [np.asarray(s) for s in stream.get_segments() if len(s) > 1]
    mid = np.concatenate([(s[1:] + s[:-1]) / 2 for s in lines])
    step = np.concatenate([np.diff(s, axis=0) for s in lines])
    p = np.zeros((len(mid), 3))
    p[:, plane.index], p[:, ih], p[:, iv] = plane.offset, mid[:, 0], mid[:, 1]
    assert np.all(paper.world.distances(p, 1.0).min(axis=1) > 0)  # they stay in free space
    g = -field.gradient(p)[:, [ih, iv]]
    length = np.linalg.norm(step, axis=1)
    ok = length > 0  # (streamplot repeats some points)
    cos = np.einsum("ij,ij->i", step[ok], g[ok]) / length[ok] / np.linalg.norm(g[ok], axis=1)
    # Weighted by length (the ink drawn): a streamline wanders inside one grid cell where the
    # in-plane direction field is singular (at the goal, on the dipole plane's ridge, where
    # -grad V leaves the plane), but elsewhere it runs along -grad V.
    ink = length[ok] / length.sum()
    assert np.sum(ink[cos > 0.9]) > 0.93
    assert np.sum(ink[cos < 0]) < 0.03


def test_a_field_works_as_a_source_and_zoom_keeps_the_n_arrow(paper):
    fig = field_figure(paper.field(), "z=0", resolution=40, extent=(-6, 6, -6, 6))
    ax = fig.axes[0]
    assert ax.get_xlim() == (-6, 6)
    arrow = _by_gid(ax, "dipole n")[0]
    assert arrow.xy == pytest.approx((0.0, 0.09 * 12))  # n = +x, north: drawn up
    with pytest.raises(DipolarNavError, match="extent"):
        field_figure(paper, "z=0", resolution=10, extent=(1, -1, 0, 1))


# -- figure 2 of the paper --------------------------------------------------------------------
def test_figure2_scenario_is_the_papers_dipole_and_its_picture_is_committed():
    sc = dn.load_scenario(ROOT / "examples" / "figure2.toml")
    assert sc.world.radius == 50.0 and sc.world.obstacles == ()
    assert np.array_equal(sc.goal.position, [0, 0, 0])
    np.testing.assert_allclose(sc.goal.heading, [1, 0, 0])
    s = field_slice(sc, "z=0", resolution=101)
    # A dipole: on the x axis -grad V points at the goal, along the axis, from both sides.
    mid = 50
    for i in (mid - 10, mid - 3, mid + 3, mid + 10):
        np.testing.assert_allclose(s.direction[mid, i], [-np.sign(s.a[i]), 0.0], atol=1e-9)
    png = ROOT / "docs" / "figure2.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (ROOT / "docs" / "figures.md").read_text()
    assert "dipolarnav field examples/figure2.toml --plane z=0 --out docs/figure2.png" in page
    assert "(figure2.png)" in page.split("dipolarnav field examples/figure2.toml", 1)[1]


# -- the command ------------------------------------------------------------------------------
def test_field_command_writes_the_png_and_says_wrote_its_path(tmp_path):
    out = tmp_path / "pics" / "f.png"
    proc = cli("field", "paper", "--plane", "y=-3.5", "--resolution", "40", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"wrote {out}" and proc.stderr == ""
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    proc = cli("field", "paper", "--resolution", "20", cwd=tmp_path)  # default plane and place
    assert proc.returncode == 0, proc.stderr
    default = Path("dipolarnav-out") / "paper" / "field-z0.png"
    assert proc.stdout.strip() == f"wrote {default}"
    assert (tmp_path / default).stat().st_size > 0


@pytest.mark.parametrize(("plane", "expected"),
                         [("w=1", "unknown axis 'w'"), ("z=abc", "'abc' is not a number"),
                          ("z=500", "misses the workspace"), ("z", "expected AXIS=VALUE"),
                          ("y=nan", "must be finite")])
def test_bad_plane_is_one_line_naming_plane_and_exit_2(tmp_path, plane, expected):
    proc = cli("field", "paper", "--plane", plane, "--resolution", "10",
               "--out", str(tmp_path / "f.png"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "--plane" in lines[0] and expected in lines[0]
    assert "Traceback" not in proc.stderr and not (tmp_path / "f.png").exists()


@pytest.mark.parametrize(("args", "expected"),
                         [(["--out", "f.xyz"], "--out f.xyz: unknown image format 'xyz'"),
                          (["--extent", "1", "-1", "0", "1"], "--extent 1 -1 0 1"),
                          (["--resolution", "0"], "--resolution: must be a positive integer")])
def test_other_bad_field_options_exit_2(tmp_path, args, expected):
    proc = cli("field", "paper", "--resolution", "10", *args, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], lines


def test_top_view_is_a_map_north_up_east_right(paper):
    """On z = c the field is drawn as a map (NED seen from above: north up, east right, not
    mirrored), the orientation of trajectory.png's top view: obstacle 1 at x = -26 (south of
    the goal), y = 8 (east) is drawn below and to the right of the goal."""
    fig = field_figure(paper, "z=7", resolution=40)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "y (east)" and ax.get_ylabel() == "x (north)"
    assert not ax.xaxis_inverted() and not ax.yaxis_inverted()
    goal = ax.transData.transform(_by_gid(ax, "goal")[0].get_xydata()[0])
    obstacle = ax.transData.transform(_sections(ax)["obstacle 1"].center)
    assert obstacle[0] > goal[0] and obstacle[1] < goal[1]  # right of and below the goal
    assert Plane("z", 0.0).screen == (1, 0, False)
    assert Plane("y", 0.0).screen == (0, 2, True) and Plane("x", 0.0).screen == (1, 2, True)
