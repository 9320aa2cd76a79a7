"""The fleet's animation: frame times, the fleet posed at a time, GIF and MP4 files."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from _fleets import mixed_fleet
from PIL import Image

from dipolarnav._errors import DipolarNavError
from dipolarnav.figures._animation import (
    _animation_figure,
    _run,
    _states_at,
    animate_fleet,
    fleet_frame_times,
)
from dipolarnav.fleet import simulate_fleet


@pytest.fixture(scope="module")
def mixed():
    return simulate_fleet(mixed_fleet(), engine="reference")


def test_frame_times_are_even_in_time_or_in_the_distance_the_fleet_flies(mixed):
    t = fleet_frame_times(mixed, 11, timing="time")
    np.testing.assert_allclose(t, np.linspace(mixed.t[0], mixed.t[-1], 11))
    tp = fleet_frame_times(mixed, 11)
    assert tp[0] == mixed.t[0] and tp[-1] == mixed.t[-1] and np.all(np.diff(tp) >= 0)
    steps = np.linalg.norm(np.diff(mixed.positions, axis=0), axis=2).sum(axis=1)
    flown = np.concatenate([[0.0], np.cumsum(steps)])
    np.testing.assert_allclose(np.diff(np.interp(tp, mixed.t, flown)), flown[-1] / 10, rtol=1e-9)
    with pytest.raises(DipolarNavError, match="timing"):
        fleet_frame_times(mixed, 5, timing="clock")
    with pytest.raises(DipolarNavError, match="at least 2 frames"):
        fleet_frame_times(mixed, 1)


def test_the_fleet_at_a_time_is_interpolated_and_knows_who_left(mixed):
    k = len(mixed.t) // 2
    mid = 0.5 * (mixed.t[k] + mixed.t[k + 1])
    states, active, before = _states_at(*_run(mixed), mid)
    np.testing.assert_allclose(states, 0.5 * (mixed.states[k] + mixed.states[k + 1]))
    assert before == k and np.array_equal(active, mixed.active[k])
    states, active, _ = _states_at(*_run(mixed), mixed.t[-1])
    np.testing.assert_array_equal(states, mixed.states[-1])
    assert not active.any()


def test_each_frame_draws_the_vehicles_in_the_world_and_crosses_for_the_others(mixed):
    fig, draw = _animation_figure(mixed)
    ax = fig.axes[0]
    draw(float(mixed.t[0]))
    flying, gone = ax.collections[-2:]
    assert len(flying._offsets3d[0]) == 4 and len(gone._offsets3d[0]) == 0
    draw(float(mixed.t[-1]))
    assert len(flying._offsets3d[0]) == 0 and len(gone._offsets3d[0]) == 4
    np.testing.assert_allclose(np.column_stack(gone._offsets3d), mixed.positions[-1])
    assert "in the world 0/4" in fig.texts[0].get_text()


def _frames(path):
    with Image.open(path) as im:
        out = []
        for i in range(im.n_frames):
            im.seek(i)
            out.append(np.asarray(im.convert("RGB"), dtype=np.int16))
    return out


def test_gif_has_fps_times_length_frames_that_differ(mixed, tmp_path):
    path = animate_fleet(mixed, tmp_path / "sub" / "fleet.gif", fps=5, length=2.0,
                         size=(400, 300), progress=False)
    assert path == tmp_path / "sub" / "fleet.gif"
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (400, 300) and im.n_frames == 10
        assert im.info["duration"] == pytest.approx(200, abs=10)
    body = [f[int(0.1 * 300):] for f in _frames(path)]  # the scene, below the title
    for a, b in zip(body, body[1:], strict=False):
        assert np.any(a != b)
    assert np.any(body[0] != body[-1], axis=2).sum() > 100


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not on PATH")
def test_mp4_with_ffmpeg(mixed, tmp_path):
    path = animate_fleet(mixed, tmp_path / "fleet.mp4", fps=4, length=1.5, size=(320, 240),
                         progress=False)
    assert path.read_bytes()[4:8] == b"ftyp"
    if shutil.which("ffprobe"):
        probe = subprocess.run(
            ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
             "stream=nb_read_frames", "-of", "json", str(path)],
            capture_output=True, text=True, check=True)
        assert int(json.loads(probe.stdout)["streams"][0]["nb_read_frames"]) == 6


@pytest.mark.parametrize(("name", "kwargs", "match"), [
    ("f.avi", {}, "unknown animation format '.avi'"),
    ("f.gif", {"fps": 0}, "fps must be a positive number"),
    ("f.gif", {"length": -1.0}, "length must be a positive number"),
    ("f.gif", {"trail": -2.0}, "trail must be a non-negative number"),
])
def test_bad_options_are_one_line_and_write_nothing(mixed, tmp_path, name, kwargs, match):
    with pytest.raises(DipolarNavError, match=match):
        animate_fleet(mixed, tmp_path / name, progress=False, **kwargs)
    assert not list(tmp_path.iterdir())


def test_progress_bar_counts_frames(mixed, tmp_path, capsys):
    animate_fleet(mixed, tmp_path / "f.gif", fps=2, length=1.0, size=(240, 180), progress=True)
    err = capsys.readouterr().err
    assert "rendering f.gif [" in err and "2/2 frames" in err


def _drawing(fig) -> list:
    """What a frame draws, artist by artist: lines' data, collections' segments and offsets."""
    ax = fig.axes[0]
    out = [fig.texts[0].get_text(), ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()]
    for line in ax.lines:
        out.append(np.asarray(line.get_data_3d(), dtype=float))
    for c in ax.collections:
        for key in ("_segments3d", "_offsets3d", "_faces"):  # lines, markers, wings
            if hasattr(c, key):
                out.append(np.asarray(getattr(c, key), dtype=float) if key != "_segments3d"
                           else [np.asarray(s, dtype=float) for s in getattr(c, key)])
    return out


def test_one_vehicle_and_a_fleet_of_one_are_drawn_by_the_same_code_alike():
    """A single vehicle's run is the fleet of one: the same frame times and the same frames
    (the aircraft glyph, the start, the flown path, |p - p_d| in the title)."""
    from types import SimpleNamespace

    from dipolarnav.fleet import antipodal

    one = simulate_fleet(antipodal(1, 20.0, duration=3.0), engine="reference")
    sc, v = one.scenario, one.scenario.vehicles[0]
    # The same flight as a single vehicle's run, read by its attributes (states (T, 6)).
    single = SimpleNamespace(t=one.t, states=one.states[:, 0], positions=one.positions[:, 0],
                             scenario=SimpleNamespace(name=sc.name, world=sc.world,
                                                      start=v.start, goal=v.goal))
    for timing in ("path", "time"):
        np.testing.assert_array_equal(fleet_frame_times(one, 7, timing=timing),
                                      fleet_frame_times(single, 7, timing=timing))
    figs = [_animation_figure(run) for run in (one, single)]
    assert [f.get_size_inches().tolist() for f, _ in figs] == [[6.0, 4.5]] * 2  # 480 x 360
    for time in (0.0, 1.3, float(one.t[-1])):
        drawn = []
        for fig, draw in figs:
            draw(time)
            drawn.append(_drawing(fig))
        assert drawn[0][0] == drawn[1][0] and "|p - p_d| = " in drawn[0][0]
        assert len(drawn[0]) == len(drawn[1]) > 8
        for a, b in zip(drawn[0][1:], drawn[1][1:], strict=True):
            if isinstance(a, list):
                assert len(a) == len(b)
                for sa, sb in zip(a, b, strict=True):
                    np.testing.assert_array_equal(sa, sb)
            else:
                np.testing.assert_array_equal(a, b)
