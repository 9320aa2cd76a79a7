"""Where the compiled code's time goes: a sampling profile (Linux perf) by compiled function.

    python benchmarks/perf_profile.py block     # simulate_batch, block engine: 1000 runs x 2000 steps
    python benchmarks/perf_profile.py single    # simulate(paper()): the default integrator
    python benchmarks/perf_profile.py fleet     # simulate_fleet: benchmarks/fleet.py's lattice of
                                                # 1000 vehicles (--neighbours 12), one thread
    python benchmarks/perf_profile.py block --seconds 20 --top 25

perf names the functions of shared libraries (libm's ``atan2``, Python's interpreter), but not
the machine code Numba compiles in memory. This script compiles the kernels into a fresh,
empty Numba cache (so that their LLVM modules are at hand: code loaded from the cache keeps
no symbol table), writes the address of every function of those modules into
``/tmp/perf-PID.map`` (the file perf reads for code generated at run time), and runs the
workload for ``--seconds`` under ``perf record`` attached to this process. The table is each
function's share of the samples, the compiled ones named as ``module.function``; functions
that LLVM inlined into their callers are counted in the callers.

Compiling into the empty cache takes 20 s to a minute (the cache is removed afterwards).
It needs ``perf`` on PATH and permission to attach to this process (``perf_event_paranoid``
at most 2 for one's own processes). Nothing is asserted: this is a diagnostic.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def demangle(name: str) -> str:
    """``dipolarnav.engines._block._law_block`` from Numba's mangled name
    ``_ZN10dipolarnav6_block10_law_blockB4v127...`` (length-prefixed components, up to the
    first that is not; ``_3clocals_3e`` is ``<locals>``); other names unchanged."""
    start = name.find("_ZN")
    if start < 0:
        return name
    i, parts = start + 3, []
    while i < len(name) and name[i].isdigit():
        j = i
        while j < len(name) and name[j].isdigit():
            j += 1
        n = int(name[i:j])
        parts.append(name[j:j + n].replace("_3clocals_3e", "<locals>"))
        i = j + n
    return ".".join(parts) if parts else name


def compiled_symbols(dispatchers) -> list[tuple[int, str]]:
    """``(address, name)`` of every function defined in the dispatchers' compiled modules."""
    out = {}
    for d in dispatchers:
        for cres in d.overloads.values():
            lib = cres.library
            module = getattr(lib, "_final_module", None)
            if module is None:
                continue
            for f in module.functions:
                if f.is_declaration:
                    continue
                address = lib.get_pointer_to_function(f.name)
                if address:
                    out[address] = f.name
    return sorted(out.items())


def write_perf_map(symbols: list[tuple[int, str]]) -> Path:
    """``/tmp/perf-PID.map``: each function from its address to the next one's (at most 1 MB)."""
    path = Path(f"/tmp/perf-{os.getpid()}.map")
    with path.open("w") as fh:
        for k, (address, name) in enumerate(symbols):
            nxt = symbols[k + 1][0] if k + 1 < len(symbols) else address + (1 << 16)
            size = min(max(nxt - address, 1), 1 << 20)
            fh.write(f"{address:x} {size:x} {demangle(name)}\n")
    return path


def workload(kind: str):
    """``(the dispatchers to name, one unit of work)`` for ``kind``, compiled (run once)."""
    import dipolarnav as dn

    paper = dn.scenarios.paper()
    if kind == "single":
        from dipolarnav.engines import _kernel

        def unit():
            dn.simulate(paper)
        unit()
        return [_kernel.run], unit
    sys.path.insert(0, str(ROOT / "benchmarks"))
    if kind == "block":
        from batch_simd import starts_for  # benchmarks/batch_simd.py: the starts of its table

        from dipolarnav.engines import _block, _kernel
        starts = starts_for(paper, 1000)
        short = paper.replace(duration=20.0)

        def unit():
            dn.simulate_batch(short, starts=starts, engine="block", workers=1, progress=False)
        dn.simulate_batch(short, starts=starts[:4], engine="block", workers=1, progress=False)
        return [_block.run_block, _kernel.run], unit
    from fleet import STEPS, lattice_fleet  # benchmarks/fleet.py: the fleet of its figures

    from dipolarnav import fleet
    from dipolarnav.engines import _fleet_kernel as fleet_kernel

    sc = lattice_fleet(1000, neighbours=12.0)

    def unit():
        fleet.simulate_fleet(sc, duration=STEPS * sc.time_step, until_all_arrived=False,
                             record_every=STEPS, threads=1, progress=False)
    unit()
    return [getattr(fleet_kernel, name) for name in dir(fleet_kernel)
            if hasattr(getattr(fleet_kernel, name), "overloads")], unit


def table(data: Path, top: int) -> str:
    """perf's report of ``data`` summed by function: the share of all samples, most first."""
    report = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--stdio",
                             "--sort", "dso,sym"], capture_output=True, text=True)
    rows = []
    for line in report.stdout.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(.+?)\s+\[\.\]\s+(.*)$", line)
        if m:
            share, dso, sym = float(m.group(1)), m.group(2), m.group(3).strip()
            if sym.startswith("0x"):
                sym = "(compiled, not named)" if "JIT" in dso else f"({dso})"
            rows.append((share, sym, dso))
    merged: dict[str, float] = {}
    for share, sym, dso in rows:
        key = sym if not dso.startswith("libpython") else "Python (the interpreter)"
        merged[key] = merged.get(key, 0.0) + share
    lines = ["| share of samples | function |", "|---|---|"]
    for key, share in sorted(merged.items(), key=lambda kv: -kv[1])[:top]:
        lines.append(f"| {share:5.1f}% | {key} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=("block", "single", "fleet"))
    parser.add_argument("--seconds", type=float, default=10.0, help="time under perf")
    parser.add_argument("--top", type=int, default=20, help="rows of the table")
    args = parser.parse_args(argv)
    if shutil.which("perf") is None:
        print("perf_profile.py: needs Linux perf on PATH (perf record, perf report)", file=sys.stderr)
        return 2
    cache = tempfile.mkdtemp(prefix="dipolarnav-profile-numba-")
    os.environ["NUMBA_CACHE_DIR"] = cache  # before Numba is imported: compile, do not load
    work = Path(tempfile.mkdtemp(prefix="dipolarnav-profile-"))
    perf_map = None
    try:
        sys.path.insert(0, str(ROOT / "src"))
        print(f"compiling the {args.kind} kernels into an empty cache (20 s to a minute)",
              file=sys.stderr)
        dispatchers, unit = workload(args.kind)
        perf_map = write_perf_map(compiled_symbols(dispatchers))
        data = work / "perf.data"
        perf = subprocess.Popen(["perf", "record", "-q", "-o", str(data), "-p",
                                 str(os.getpid())], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        time.sleep(0.5)
        if perf.poll() is not None:
            print(f"perf_profile.py: perf record could not attach: {perf.stderr.read().strip()}",
                  file=sys.stderr)
            return 2
        end = time.perf_counter() + args.seconds
        units = 0
        while time.perf_counter() < end:
            unit()
            units += 1
        perf.send_signal(signal.SIGINT)
        perf.wait(timeout=60)
        print(f"{args.kind}: {units} units of work in {args.seconds:g} s under perf")
        print(table(data, args.top))
        return 0
    finally:
        shutil.rmtree(cache, ignore_errors=True)
        shutil.rmtree(work, ignore_errors=True)
        if perf_map is not None:
            perf_map.unlink(missing_ok=True)


if __name__ == "__main__":
    sys.exit(main())
