"""The animation of a flight: frame times, the aircraft glyph, GIF and MP4 files, the command."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

import dipolarnav as dn
from dipolarnav import DipolarNavError, kinematics
from dipolarnav.plotting import aircraft_glyph, animate, check_animation_path, frame_times


def cli(*args: str, cwd: Path | None = None, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dipolarnav", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


@pytest.fixture(scope="module")
def short_run():
    return dn.simulate(dn.scenarios.paper(), duration=5.0)


def test_frame_times_span_the_run_evenly_in_time_or_along_the_path(short_run):
    t = frame_times(short_run, 11, timing="time")
    np.testing.assert_allclose(t, np.linspace(0.0, 5.0, 11))
    tp = frame_times(short_run, 11, timing="path")
    assert tp[0] == 0.0 and tp[-1] == short_run.t[-1] and np.all(np.diff(tp) >= 0)
    # Equal path length between frames: the arc length flown, at the frame times.
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(short_run.positions, axis=0),
                                                          axis=1))])
    np.testing.assert_allclose(np.diff(np.interp(tp, short_run.t, arc)), arc[-1] / 10, rtol=1e-9)
    # The vehicle is fast at first: along the path, early frames are closer in time.
    assert tp[1] < t[1]
    with pytest.raises(DipolarNavError, match="timing"):
        frame_times(short_run, 5, timing="clock")


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3))
def test_glyph_fuselage_follows_the_heading_and_wings_the_body_y_axis(attitude, position):
    state = np.array(position + attitude)
    g = aircraft_glyph(state, 2.0)
    nose_dir = g["fuselage"][1] - g["fuselage"][0]
    np.testing.assert_allclose(nose_dir / 2.0, kinematics.heading(attitude), atol=1e-12)
    np.testing.assert_allclose(g["fuselage"].mean(axis=0), position, atol=1e-9)
    R = kinematics.J1(attitude)
    starboard_tip = g["starboard"][1] - g["port"][1]  # tip to tip, from port to starboard
    np.testing.assert_allclose(starboard_tip / 2.0, R[:, 1], atol=1e-12)
    fin = g["fin"][1] - g["fin"][0]
    assert fin @ R[:, 2] < 0 and abs(fin @ R[:, 1]) < 1e-9  # up (body -z), in the symmetry plane


def test_glyph_at_zero_attitude_points_north_with_the_fin_up():
    g = aircraft_glyph(np.zeros(6), 1.0)
    np.testing.assert_allclose(g["fuselage"], [[-0.5, 0, 0], [0.5, 0, 0]])
    assert g["fin"][1][2] < 0  # NED: up is -z
    assert g["starboard"][1][1] > 0 > g["port"][1][1]  # starboard wing east


def _frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for i in range(im.n_frames):
            im.seek(i)
            out.append(np.asarray(im.convert("RGB"), dtype=np.int16))
    return out


def test_gif_has_fps_times_length_frames_that_differ(short_run, tmp_path):
    path = animate(short_run, tmp_path / "sub" / "flight.gif", fps=6, length=2.0, progress=False)
    assert path == tmp_path / "sub" / "flight.gif"
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (480, 360)
        assert im.n_frames == 12
        assert im.info["duration"] == pytest.approx(1000 / 6, abs=10)
    frames = _frames(path)
    body = [f[int(0.1 * 360):] for f in frames]  # below the title line: the scene only
    for a, b in zip(body, body[1:], strict=False):
        assert np.any(a != b)  # the vehicle moves (and the path grows) in every frame
    moved = np.any(body[0] != body[-1], axis=2)
    assert moved.sum() > 200
    assert path.stat().st_size < 3_000_000


def test_progress_bar_counts_frames(short_run, tmp_path, capsys):
    animate(short_run, tmp_path / "f.gif", fps=2, length=2.0, progress=True)
    err = capsys.readouterr().err
    assert "rendering f.gif [" in err and "4/4 frames" in err and "100%" in err


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not on PATH")
def test_mp4_with_ffmpeg(short_run, tmp_path):
    path = animate(short_run, tmp_path / "flight.mp4", fps=5, length=2.0, progress=False)
    data = path.read_bytes()
    assert data[4:8] == b"ftyp"
    if shutil.which("ffprobe"):
        probe = subprocess.run(
            ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
             "stream=nb_read_frames,width,height", "-of", "json", str(path)],
            capture_output=True, text=True, check=True)
        stream = json.loads(probe.stdout)["streams"][0]
        assert int(stream["nb_read_frames"]) == 10
        assert (stream["width"], stream["height"]) == (480, 360)


@pytest.mark.parametrize(("name", "expected"),
                         [("f.avi", "unknown animation format '.avi'"),
                          ("f", "unknown animation format '(no extension)'")])
def test_unknown_extension_raises(name, expected):
    with pytest.raises(DipolarNavError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        check_animation_path(name)


def test_run_animate_writes_the_gif(tmp_path):
    gif = tmp_path / "flight.gif"
    proc = cli("run", "paper", "--out", str(tmp_path / "o"), "--duration", "2", "--no-figures",
               "--animate", str(gif), "--fps", "4", "--animation-length", "1.5",
               "--animation-timing", "time")
    assert proc.returncode == 1, proc.stderr  # a 2 s run times out
    assert f"wrote the animation {gif} (6 frames at 4 fps)" in proc.stdout
    with Image.open(gif) as im:
        assert im.n_frames == 6


@pytest.mark.parametrize(("name", "path_env", "expected"),
                         [("f.avi", None, "--animate f.avi: unknown animation format '.avi'"),
                          ("f.mp4", "empty", "--animate f.mp4: writing .mp4 needs ffmpeg on PATH")])
def test_bad_animate_is_one_line_exit_2_before_simulating(tmp_path, name, path_env, expected):
    env = None
    if path_env == "empty":
        env = dict(os.environ, PATH=str(tmp_path))  # no ffmpeg there
    proc = cli("run", "paper", "--out", str(tmp_path / "o"), "--animate", name, cwd=tmp_path,
               env=env)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dipolarnav: error: {expected}")
    assert not (tmp_path / "o" / "summary.json").exists()


@pytest.mark.parametrize("size", [(480, 360), (640, 360), (320, 320)])
def test_frames_are_not_cut(short_run, size):
    """Everything the 3D axes draw (the box, tick labels, axis titles) and the title lie in
    the frame, at the first and last frame: nothing is cut at the bottom or the sides."""
    from dipolarnav.figures._animation import _animation_figure

    fig, draw = _animation_figure(short_run, size=size)
    for time in (short_run.t[0], short_run.t[-1]):
        draw(float(time))
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        frame = fig.bbox
        for artist in [fig.axes[0], *fig.texts]:
            box = artist.get_tightbbox(renderer)
            assert box.x0 >= frame.x0 - 0.5 and box.y0 >= frame.y0 - 0.5, (size, box, frame)
            assert box.x1 <= frame.x1 + 0.5 and box.y1 <= frame.y1 + 0.5, (size, box, frame)
