"""Sweep design errors once, by key path; huge designs counted, not materialised."""

from __future__ import annotations

import io
import itertools

import pytest

from dipolarnav import ScenarioError
from dipolarnav.cli import main
from dipolarnav.experiments._sweep_design import GridPoints, SweepDesign


def problems(text: str) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        SweepDesign.from_text(text, source="s.toml")
    return info.value.problems


@pytest.mark.parametrize("text, expected", [
    ('name = "x"\nreplicates = 10\n[grid]\n"field.k" = [2, -4, 6]\n',
     ['s.toml: grid."field.k"[1]: must be positive, got -4']),
    ('name = "x"\nreplicates = 10\n[grid]\n"controller.k_phi" = [1.0, [1.0, -2.0, 3.0]]\n',
     ['s.toml: grid."controller.k_phi"[1][1]: must be positive, got -2']),
    ('name = "x"\n[grid]\n"vehicle.radius" = [1.0, 1e200]\n',
     ['s.toml: grid."vehicle.radius"[1]: 1e+200 is beyond the largest length the field '
      'represents (1e+150; its squares must stay finite)']),
    ('name = "x"\n[set]\n"field.eps" = -1.0\n[grid]\n"field.k" = [2.0, 4.0]\n',
     ['s.toml: set."field.eps": must be positive, got -1']),
    ('name = "x"\nreplicates = 5\n[random_world]\nn_obstacles = 2\n[grid]\n'
     '"random_world.gap" = [1.0, -2.0]\n',
     ['s.toml: grid."random_world.gap"[1]: must be a finite non-negative number, got -2.0']),
    ('name = "x"\n[grid]\n"field.k" = [1e-300]\n',
     ['s.toml: grid."field.k"[0]: must be between 1e-06 and 1e+06 (outside, the field is flat '
      'in double precision), got 1e-300']),
])
def test_a_bad_value_is_one_line_naming_its_key_path(text, expected):
    assert problems(text) == expected


def test_the_cli_prints_one_line_for_a_bad_grid_value(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\nreplicates = 10\n[grid]\n"field.k" = [2, -4, 6]\n')
    for command in (["validate", str(path)], ["sweep", str(path), "--out", str(tmp_path / "o")]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f'dipolarnav: error: {path}: grid."field.k"[1]: must be positive, got -4']


def test_related_keys_swept_together_are_judged_per_run():
    """time_step 300 is too long for the base's 250 s, but every run here lasts 500 s."""
    design = SweepDesign.from_text('name = "x"\n[grid]\n"simulation.duration" = [500.0]\n'
                                   '"simulation.time_step" = [300.0]\n')
    design.check_runs()


def test_a_huge_deterministic_design_is_counted_and_checked_per_point(capsys):
    design = SweepDesign.from_text('name = "huge"\nreplicates = 100000000\n[grid]\n'
                                   '"field.k" = [2.0, 4.0]\n')
    assert design.n_runs == 200_000_000 and not design.replicates_differ
    design.check_runs()  # two scenarios, not 2e8
    assert design.scenario_for(199_999_999).k == 4.0


def test_a_huge_random_design_shows_progress_while_it_builds(monkeypatch):
    design = SweepDesign.from_text('name = "r"\nreplicates = 100000000\n[random_world]\n'
                                   '[random_start]\n')
    assert design.replicates_differ and design.n_runs == 100_000_000
    stream = io.StringIO()
    import dipolarnav._progress as progress_module

    original = progress_module.ProgressBar.__init__

    def to_stream(self, *args, **kwargs):
        original(self, *args, **kwargs | {"stream": stream, "interval": 0.0})

    monkeypatch.setattr(progress_module.ProgressBar, "__init__", to_stream)
    design.check_runs(range(600), progress=True)
    text = stream.getvalue()
    assert "sweep r: building the scenarios of 600 runs" in text and "600/600 runs" in text


def test_grid_points_are_computed_from_their_index():
    grid = {"a": [1, 2, 3], "b": [4, 5], "c": [6, 7, 8, 9]}
    assert list(GridPoints(grid)) == [dict(zip(grid, combo, strict=True))
                                      for combo in itertools.product(*grid.values())]
    many = GridPoints({f"k{i}": list(range(100)) for i in range(8)})  # 1e16 points
    assert len(many) == 10**16 and many[10**16 - 1] == {f"k{i}": 99 for i in range(8)}
    design = SweepDesign.from_text('name = "g"\n[grid]\n' + "".join(
        f'"{key}" = [{", ".join(str(1.0 + j / 10) for j in range(40))}]\n'
        for key in ("field.k", "field.eps", "controller.k_u", "controller.k_z",
                    "simulation.position_tolerance")))
    assert design.n_points == 40**5


def test_a_problem_every_run_shares_is_one_line_with_a_count():
    design = SweepDesign.from_text('name = "x"\nreplicates = 4\n[random_world]\n'
                                   'n_obstacles = 5\nobstacle_radius = [60.0, 70.0]\n')
    with pytest.raises(ScenarioError) as info:
        design.check_runs()
    assert info.value.problems == [
        "sweep: run 0 (point 0, replicate 0) and 3 more runs like it (every run): random_world."
        + info.value.problems[0].partition(": random_world.")[2]]
    assert "could not place obstacle" in info.value.problems[0]


def test_huge_integers_in_a_design_are_one_line():
    big = 10**400
    assert problems(f'name = "x"\n[grid]\n"field.k" = [{big}]\n') == [
        's.toml: grid."field.k"[0]: must be a finite number or \"auto\", got an integer of 401 digits']
    assert problems(f'name = "x"\n[random_world]\n[random]\n"random_world.n_obstacles" = '
                    f'{{integers = [0, {big}]}}\n')[0].startswith(
        's.toml: random."random_world.n_obstacles".integers: must be two integers [low, high] '
        'with low <= high (both included), got [0, an integer of 401 digits]')
