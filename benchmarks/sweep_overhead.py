"""What a sweep costs on top of the runs it makes, and what a local Dask cluster costs.

The baseline, measured in the same process: ``simulate_batch`` on the same scenarios (all
cores, no files). Then ``run_sweep`` on the same design (scenarios built and checked up front,
results written as Parquet parts, the summary skipped), alternating with the baseline, and
the ratio of the medians. With ``--dask N``, the same sweep on a ``LocalCluster`` of N worker
processes (cluster start-up timed apart). Prints one table.

Run: ``python benchmarks/sweep_overhead.py`` (about a minute; ``--runs``, ``--repeats``,
``--dask 2``). The first run after installing also compiles the kernel.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import dipolarnav as dn

DESIGN = """
name = "overhead"
scenario = "paper"
seed = 7
replicates = {replicates}
chunk_size = 50

[set]
"simulation.duration" = 60.0

[grid]
"field.k" = [4.0, 6.0]

[random_world]
[random_start]
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=400, help="runs in the sweep (default 400)")
    parser.add_argument("--repeats", type=int, default=3, help="alternating repeats (default 3)")
    parser.add_argument("--dask", type=int, default=0, metavar="N",
                        help="also time a LocalCluster of N worker processes")
    args = parser.parse_args()
    design = dn.SweepDesign.from_text(DESIGN.format(replicates=max(args.runs // 2, 1)))
    scenarios = [design.scenario_for(r) for r in range(design.n_runs)]
    work = Path(tempfile.mkdtemp(prefix="dipolarnav-sweep-bench-"))
    dn.simulate_batch(scenarios[:4], progress=False)  # compile or load the kernel

    def sweep(**options) -> float:
        out = work / "out"
        shutil.rmtree(out, ignore_errors=True)
        t = time.perf_counter()
        dn.run_sweep(design, out, progress=False, summarize=False, **options)
        return time.perf_counter() - t

    raw, swept = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        dn.simulate_batch(scenarios, progress=False)
        raw.append(time.perf_counter() - t)
        swept.append(sweep())
    t = time.perf_counter()
    [design.scenario_for(r) for r in range(design.n_runs)]
    build = time.perf_counter() - t
    rows = [
        (f"simulate_batch, {design.n_runs} runs (baseline)", f"{statistics.median(raw):.2f} s", "1"),
        ("run_sweep, the same runs, written as Parquet", f"{statistics.median(swept):.2f} s",
         f"{statistics.median(swept) / statistics.median(raw):.2f}x the baseline"),
        ("  building every run's scenario (done up front)", f"{build * 1e3 / design.n_runs:.2f} ms/run",
         f"{build / statistics.median(raw):.1%} of the baseline"),
    ]
    if args.dask:
        from distributed import Client, LocalCluster

        t = time.perf_counter()
        with LocalCluster(n_workers=args.dask, threads_per_worker=1, processes=True,
                          dashboard_address=":0") as cluster, Client(cluster) as client:
            start = time.perf_counter() - t
            client.run(lambda: dn.simulate_batch(scenarios[:2], progress=False))  # warm workers
            on_dask = statistics.median(sweep(scheduler=cluster.scheduler_address)
                                        for _ in range(args.repeats))
        rows += [(f"LocalCluster of {args.dask} worker processes, start-up", f"{start:.2f} s", ""),
                 ("run_sweep on it (warm workers)", f"{on_dask:.2f} s",
                  f"{on_dask / statistics.median(raw):.2f}x the baseline")]
    shutil.rmtree(work, ignore_errors=True)
    width = max(len(r[0]) for r in rows) + 2
    print(f"{'what':{width}} {'measured':>14}   ratio")
    for what, measured, ratio in rows:
        print(f"{what:{width}} {measured:>14}   {ratio}")


if __name__ == "__main__":
    main()
