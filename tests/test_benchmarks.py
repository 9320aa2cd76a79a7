"""The benchmark script runs (tiny sizes), and its one correctness number holds.

Speeds are reported by ``benchmarks/bench.py``, never asserted (machines are noisy). What is
checked: every section runs and reports finite positive times, and the compiled closed loop
ends where the C yardstick ends (when a C compiler is present).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _numbers(tree):
    if isinstance(tree, dict):
        for value in tree.values():
            yield from _numbers(value)
    elif isinstance(tree, int | float) and not isinstance(tree, bool):
        yield tree


def test_benchmark_smoke_run(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench.py"), "--smoke",
                           "--json", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = json.loads(out.read_text())
    for section in ("per_step", "solve_ivp", "batch", "scaling", "startup", "memory"):
        assert section in results, section
    assert all(math.isfinite(x) for x in _numbers(results))
    per_step = results["per_step"]
    assert per_step["compiled_plain"] > 0 and per_step["numpy_reference"] > 0
    assert set(results["scaling"]) == {"0", "3", "10", "30", "100", "1000"}
    if "c_yardstick" in per_step:  # limit.c prints the end state with 6 decimals
        assert per_step["end_state_difference_vs_c"] < 2e-6
    table = proc.stdout
    assert "C yardstick" in table or "c_yardstick" not in per_step
    assert "NumPy reference" in table and "simulate_batch" in table and "m = 1000" in table
