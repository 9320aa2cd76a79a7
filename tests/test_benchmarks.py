"""The benchmark script runs (tiny sizes), and its one correctness number holds.

Speeds are reported by ``benchmarks/bench.py``, never asserted (machines are noisy). What is
checked: every section runs and reports finite positive times, and the compiled closed loop
ends where the C yardstick (``benchmarks/c/limit.c``) ends, when a C compiler is present.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _numbers(tree):
    if isinstance(tree, dict):
        for value in tree.values():
            yield from _numbers(value)
    elif isinstance(tree, int | float) and not isinstance(tree, bool):
        yield tree


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench.py"), "--smoke",
                           "--json", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(out.read_text()), proc.stdout


def test_benchmark_smoke_run(smoke):
    results, table = smoke
    for section in ("per_step", "solve_ivp", "batch", "scaling", "startup", "memory"):
        assert section in results, section
    assert all(math.isfinite(x) for x in _numbers(results))
    per_step = results["per_step"]
    assert per_step["compiled_plain"] > 0 and per_step["numpy_reference"] > 0
    assert set(results["scaling"]) == {"0", "3", "10", "30", "100", "1000"}
    assert "NumPy reference" in table and "simulate_batch" in table and "m = 1000" in table


def test_compiled_loop_ends_where_the_c_yardstick_does(smoke):
    results, table = smoke
    per_step = results["per_step"]
    if "c_yardstick" not in per_step:
        assert "C yardstick (benchmarks/c/limit.c)" in table and "not measured" in table
        pytest.skip(f"C yardstick not measured: {per_step['c_yardstick_not_measured']}")
    assert "C yardstick" in table
    assert per_step["end_state_difference_vs_c"] < 2e-6  # limit.c prints 6 decimals


def test_the_c_yardstick_is_the_repositorys_own_file():
    source = ROOT / "benchmarks" / "c" / "limit.c"
    assert "ns_per_rk4_step" in source.read_text()
    bench = (ROOT / "benchmarks" / "bench.py").read_text()
    assert 'YARDSTICK = ROOT / "benchmarks" / "c" / "limit.c"' in bench and "../shared" not in bench


def test_single_loop_benchmark_runs_and_its_c_baseline_ends_where_plain_rk4_does(tmp_path):
    """benchmarks/single_loop.py (the paper run against batch.c's scalar build): it runs, its
    times are finite and positive, and the C program integrates the same closed loop (its end
    state is the compiled plain RK4's, to round-off: gcc contracts products into FMAs)."""
    out = tmp_path / "single.json"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "single_loop.py"), "--smoke",
                           "--json", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = json.loads(out.read_text())
    assert results["status"] == "reached" and results["loop_ns_per_step"] > 0
    assert results["same_loop_ns_per_step"] > 0
    if "c_scalar" in results:
        assert "not measured" in proc.stdout
        pytest.skip(results["c_scalar"])
    assert results["c_scalar_ns_per_step"] > 0 and math.isfinite(results["ratio_loop_to_c"])
    assert results["c_vs_plain_rk4_end_difference"] < 1e-9
    # batch.c's loop written in Numba integrates the same closed loop as the C program.
    assert results["c_vs_same_loop_end_difference"] < 1e-9


def test_the_c_baseline_of_the_single_loop_is_the_repositorys_own_file():
    source = ROOT / "benchmarks" / "c" / "batch.c"
    assert "omp simd" in source.read_text()
    bench = (ROOT / "benchmarks" / "single_loop.py").read_text()
    assert 'BATCH_C = ROOT / "benchmarks" / "c" / "batch.c"' in bench and "../shared" not in bench


def _perf_profile():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import perf_profile
    finally:
        sys.path.pop(0)
    return perf_profile


def test_perf_profile_names_numbas_functions():
    """benchmarks/perf_profile.py: Numba's mangled names become ``module.function``."""
    from dipolarnav.engines import _kernel

    perf_profile = _perf_profile()
    _kernel.clearance(0.0, 0.0, 0.0, np.zeros(18), np.zeros((0, 4)))
    mangled = next(iter(_kernel.clearance.overloads.values())).fndesc.mangled_name
    assert mangled.startswith("_ZN")
    assert perf_profile.demangle(mangled) == "dipolarnav.engines._kernel.clearance"
    assert perf_profile.demangle("cfunc." + mangled) == "dipolarnav.engines._kernel.clearance"
    assert perf_profile.demangle("__ieee754_atan2_fma") == "__ieee754_atan2_fma"


def test_perf_profile_sums_perf_report_by_function(monkeypatch, tmp_path):
    perf_profile = _perf_profile()
    report = "\n".join([
        "# Overhead  Shared Object  Symbol",
        "    41.00%  [JIT] tid 4359             [.] dipolarnav.engines._block._law_block",
        "    11.90%  libpython3.11.so.1.0       [.] _PyEval_EvalFrameDefault",
        "     0.80%  libm.so.6                  [.] __ieee754_atan2_fma",
        "     0.50%  libpython3.11.so.1.0       [.] gc_collect_main",
        "     0.30%  [JIT] tid 4359             [.] 0x00007f9ff8a7be35",
    ])
    monkeypatch.setattr(perf_profile.subprocess, "run",
                        lambda *a, **k: subprocess.CompletedProcess(a, 0, report, ""))
    rows = perf_profile.table(tmp_path / "perf.data", 10).splitlines()
    assert rows[2] == "|  41.0% | dipolarnav.engines._block._law_block |"
    assert rows[3] == "|  12.4% | Python (the interpreter) |"
    assert rows[4] == "|   0.8% | __ieee754_atan2_fma |"
    assert rows[5] == "|   0.3% | (compiled, not named) |"


def test_perf_profile_without_perf_says_so_in_one_line(monkeypatch, capsys):
    perf_profile = _perf_profile()
    monkeypatch.setattr(perf_profile.shutil, "which", lambda name: None)
    assert perf_profile.main(["block"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "perf_profile.py: needs Linux perf on PATH (perf record, perf report)"
