"""The classic (Koditschek-Rimon) field, H = 1, under the same law: formulas, kernel, files, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from _worlds import free_points

import dipolarnav as dn
from dipolarnav import ClassicField, DipolarField, Pose, Scenario, ScenarioError, Sphere, World
from dipolarnav.cli import main
from dipolarnav.engines import _kernel
from dipolarnav.engines._simulate import _pack
from dipolarnav.scenarios._file import parse_scenario

WORLD = World(40.0, [Sphere((-15, 3, 2), 5), Sphere((10, -12, 4), 4), Sphere((5, 14, -8), 6)])
GOAL = Pose((2.0, -1.0, 0.5), (0.1, 0.3, -0.7))


def _naive_value(p: np.ndarray, k: float, r: float) -> float:
    """gamma / (gamma^k + G beta0)^(1/k) with the product written out (fine in this small world)."""
    gamma = float((p - GOAL.position) @ (p - GOAL.position))
    G = np.prod([float((p - o.center) @ (p - o.center)) - (o.radius + r) ** 2 for o in WORLD.obstacles])
    beta0 = (WORLD.radius - r) ** 2 - float(p @ p)
    return gamma / (gamma**k + G * beta0) ** (1 / k)


@pytest.mark.parametrize("k", [2.0, 3.0, 4.0])
def test_value_gradient_hessian_against_the_formula_and_finite_differences(k):
    field = ClassicField(WORLD, GOAL, vehicle_radius=1.0, k=k)
    rng = np.random.default_rng(int(k))
    eye = np.eye(3)
    for p in free_points(rng, WORLD, 1.0, 25, min_clearance=0.5):
        v = float(field.value(p))
        assert v == pytest.approx(_naive_value(p, k, 1.0), rel=1e-12)
        L = min(1.0, float(np.linalg.norm(p - GOAL.position)))
        h = 1e-5 * L
        fd = np.array([(_naive_value(p + h * e, k, 1.0) - _naive_value(p - h * e, k, 1.0)) / (2 * h)
                       for e in eye])
        g = field.gradient(p)
        assert np.linalg.norm(fd - g) <= 1e-6 * np.linalg.norm(g) + 1e-15 / h
        h2 = 1e-4 * L
        fdh = np.array([(field.gradient(p + h2 * e) - field.gradient(p - h2 * e)) / (2 * h2) for e in eye])
        Hs = field.hessian(p)
        assert np.linalg.norm(fdh.T - Hs) <= 1e-5 * np.linalg.norm(Hs) + 1e-14 / h2


def test_classic_differs_from_dipolar_only_through_H():
    classic = ClassicField(WORLD, GOAL, vehicle_radius=1.0, k=4)
    dipolar = DipolarField(WORLD, GOAL, vehicle_radius=1.0, k=4, eps=0.1)
    p = free_points(np.random.default_rng(1), WORLD, 1.0, 50, min_clearance=0.5)
    # V^-k = 1 + H G beta0 / gamma^k, so V_c^-k - 1 = (V_d^-k - 1) / H.
    H = 0.1 + ((p - GOAL.position) @ dipolar.normal) ** 2
    np.testing.assert_allclose(classic.value(p) ** -4 - 1, (dipolar.value(p) ** -4 - 1) / H, rtol=1e-9)
    assert "ClassicField(" in repr(classic) and "eps" not in repr(classic)


def test_kernel_classic_field_matches_the_numpy_reference():
    sc = Scenario(world=WORLD, start=Pose((20, 20, 0)), goal=GOAL, field_kind="classic", eps=0.3)
    field = sc.field()
    assert isinstance(field, ClassicField)
    params, obstacles = _pack(sc)
    assert params[8] == 1.0 and params[17] == 0.0  # H = 1, whatever eps says
    rng = np.random.default_rng(2)
    for p in free_points(rng, WORLD, 1.0, 60, min_clearance=0.05):
        V, gx, gy, gz = _kernel.potential_gradient(p[0], p[1], p[2], params, obstacles)
        assert V == pytest.approx(float(field.value(p)), rel=1e-12, abs=1e-15)
        g = field.gradient(p)
        np.testing.assert_allclose([gx, gy, gz], g, rtol=1e-9, atol=1e-12 * np.linalg.norm(g))
        h = rng.normal(size=3)
        h /= np.linalg.norm(h)
        curv = _kernel.curvature_along(p[0], p[1], p[2], h[0], h[1], h[2], params, obstacles)
        ref = float(h @ field.hessian(p) @ h)
        assert curv == pytest.approx(ref, rel=1e-7, abs=1e-9 * np.abs(field.hessian(p)).max())


def test_the_dipole_buys_the_arrival_heading():
    """The paper's scenario at a position tolerance of 0.3: both fields reach the goal; with the
    dipole the heading error keeps shrinking (22 deg), without it the vehicle arrives from
    wherever its path came (45 deg)."""
    paper = dn.scenarios.paper().replace(position_tolerance=0.3, duration=600.0)
    runs = dn.simulate_batch([paper, paper.replace(field_kind="classic")], record_every=10**6)
    dipolar, classic = runs
    assert dipolar.success and classic.success
    assert dipolar.metrics["field"] == "dipolar" and classic.metrics["field"] == "classic"
    d_err, c_err = (math.degrees(r.metrics["final_heading_error"]) for r in runs)
    assert c_err > 40 and d_err < 25 and d_err < 0.6 * c_err
    assert classic.metrics["min_clearance"] > 0


def test_field_kind_validation_and_files(tmp_path):
    with pytest.raises(ScenarioError, match="field_kind: must be one of 'dipolar', 'classic', got 'kr'"):
        Scenario(world=WORLD, start=Pose((20, 20, 0)), field_kind="kr")
    data = {"world": {"radius": 40.0}, "start": {"position": [20.0, 20.0, 0.0]}, "field": {"kind": "nope"}}
    with pytest.raises(ScenarioError, match=r"field\.kind: must be one of"):
        parse_scenario(data)
    data["field"]["kind"] = 3
    with pytest.raises(ScenarioError, match=r"field\.kind: must be a string"):
        parse_scenario(data)
    data["field"]["kind"] = "classic"
    sc = parse_scenario(data)
    assert sc.field_kind == "classic"
    assert dn.load_scenario(_write(tmp_path, dn.scenario_to_toml(sc))) == sc
    default = parse_scenario({"world": {"radius": 40.0}, "start": {"position": [20.0, 20.0, 0.0]}})
    assert default.field_kind == "dipolar"


def _write(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_cli_field_option(tmp_path, capsys):
    out = tmp_path / "classic"
    code = main(["run", "paper", "--field", "classic", "--duration", "5", "--no-figures", "--out", str(out)])
    assert code == 1  # timeout at 5 s
    assert "paper (classic field): timeout" in capsys.readouterr().out
    assert json.loads((out / "summary.json").read_text())["field"] == "classic"
    assert 'kind = "classic"' in (out / "scenario.toml").read_text()
    with pytest.raises(SystemExit) as err:
        main(["run", "paper", "--field", "koditschek"])
    assert err.value.code == 2
    assert "argument --field: invalid choice: 'koditschek'" in capsys.readouterr().err
