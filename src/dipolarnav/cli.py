"""The ``dipolarnav`` command line: run a scenario, write its table, summary and figures.

It only parses arguments, calls the library and reports; it adds no mathematics.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import re
import sys
import time
import warnings
from pathlib import Path

from . import __version__
from ._errors import DipolarNavError, FlatFieldWarning, ScenarioError
from ._files import load_run
from .engines._simulation import simulate
from .model._critical import DEFAULT_K_GRID, critical_points, find_k
from .model._limits import recording_bytes
from .results._run_folder import IMAGE_FORMATS, prepare_run_folder, write_run_folder
from .scenarios import _builtin as scenarios
from .scenarios._file import (
    json_schema_text,
    parse_scenario,
    parse_with_settings,
    read_scenario_data,
    scenario_to_data,
    scenario_to_toml,
)
from .scenarios._format import parse_toml, read_text_file
from .scenarios._k_warning import uncertified_k_warning
from .scenarios._scenario import FIELD_KINDS, Scenario

EXIT_OK = 0
EXIT_NOT_REACHED = 1
EXIT_BAD_INPUT = 2
VIEWER_FILE = "viewer.html"

_DESCRIPTION = """\
Dipolar navigation of a 3D nonholonomic (aircraft-like) vehicle: the dipolar navigation
function and discontinuous feedback law of Roussos, Dimarogonas & Kyriakopoulos (ACC 2008),
simulated and checked.

exit codes (each command's --help says more):
  run       0 reached the goal and passed the Lyapunov check; 1 it ended otherwise (collided,
            left_workspace, stalled, timeout, diverged, step_limit, or the check failed);
            a fleet: 0 every vehicle reached its goal, nothing collided and the step check
            passed, 1 otherwise
  check     0 the goal is the only minimum found (--find-k: a k of the grid works); 1 not
  sweep     0 the sweep completed, whatever its runs did; 130 interrupted (resumable)
  validate, field, view, schema, scenario: 0 done
  every command: 2 bad input (an invalid scenario, file or option, or an output that cannot
            be written or holds another run's results), one line per problem on stderr."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line and exit code 2, as for bad scenarios
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


#: ``run --engine``: the engine of :func:`dipolarnav.simulate` each value names, by the
#: library's names (none given: ``auto``, the per-run kernel for one vehicle, the fleet
#: kernel for a fleet); ``compiled``, the option's name for ``auto`` before, is kept.
RUN_ENGINES = {"auto": "auto", "kernel": "kernel", "fleet": "fleet", "reference": "reference",
               "compiled": "auto"}
#: The names ``run --help`` lists (the alias is said in words).
RUN_ENGINE_NAMES = ("auto", "kernel", "fleet", "reference")


def _run_engine(text: str) -> str:
    """``--engine``'s value: one of :data:`RUN_ENGINES`; ``block``, the library's engine of
    batches, is refused in words (``run`` flies one run)."""
    if text == "block":
        raise argparse.ArgumentTypeError(
            "'block' flies a batch of independent runs (dn.simulate with starts, or "
            "'dipolarnav sweep'); 'run' flies one run: auto, kernel, fleet or reference")
    if text not in RUN_ENGINES:
        raise argparse.ArgumentTypeError(
            f"invalid choice: {text!r} (choose from {', '.join(RUN_ENGINE_NAMES)}; "
            f"compiled is auto's old name)")
    return text


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _integer_at_least(minimum: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be a {what} integer, got {text!r}")
        return value

    return parse


_positive_int = _integer_at_least(1, "positive")
_non_negative_int = _integer_at_least(0, "non-negative")


def _plane(text: str):
    from .figures._field_figure import Plane  # Matplotlib only when a figure is wanted

    try:
        return Plane.parse(text)
    except DipolarNavError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _k_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(
            f"must be a comma-separated list of positive numbers, got {text!r}")
    return values


def _add_scenario_argument(parser: argparse.ArgumentParser, *, optional: bool = False,
                           winning_options: str = "") -> None:
    parser.add_argument("scenario", metavar="SCENARIO", nargs="?" if optional else None,
                        help=f"built-in scenario ({', '.join(scenarios.NAMES)}) or a .toml file"
                             + (" (or --from-sweep DIR --run ID)" if optional else ""))
    _add_set_option(parser, winning_options)


def _add_set_option(parser: argparse.ArgumentParser, winning_options: str = "") -> None:
    """``--set``; ``winning_options`` names this command's options that override it, if any."""
    wins = f"; {winning_options} still win" if winning_options else ""
    parser.add_argument("--set", metavar="KEY.PATH=VALUE", dest="settings", action="append",
                        default=[],
                        help="override one value of the scenario, such as field.k=2, "
                             "controller.k_phi=4, start.attitude_deg=[0,30,90] or "
                             "world.obstacles[1].radius=5; of a fleet file such as "
                             "vehicles[3].start.position=[1,2,3], fleet.n=64 or "
                             "sensing_radius=10 (a TOML value; repeatable; checked "
                             f"as the file is{wins})")


def _add_progress_option(parser: argparse.ArgumentParser, when: str = "") -> None:
    """``--progress``/``--no-progress``; ``when`` says when the default shows the bar."""
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help=f"show a progress bar on stderr (default: on a terminal{when})")


def _progress(args: argparse.Namespace) -> bool | None:
    """``--progress`` as given; with ``--quiet`` and neither ``--progress`` nor
    ``--no-progress``, no bar."""
    return False if args.quiet and args.progress is None else args.progress


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dipolarnav", description=_DESCRIPTION,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"dipolarnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser(
        "run", help="simulate a scenario and write its results",
        description=(
            "Simulate a scenario (a built-in name such as 'paper', or a TOML scenario file) "
            "with fixed-step RK4, and write into the output folder:\n"
            "  trajectory.csv  one row per recorded step, columns t, x, y, z, bank, elevation,\n"
            "                  azimuth, u, w1, w2, w3, potential (V), clearance, nearest,\n"
            "                  yaw_rate (body r); the same in trajectory.parquet\n"
            "  summary.json    status and metrics (time to goal, errors, clearance, ...)\n"
            "  scenario.toml   the scenario as run (with the overrides applied)\n"
            "  trajectory.png  the path: the whole workspace in 3D, a top and a side view\n"
            "  history.png     distance to the goal, Euler angles, heading error, u over time\n"
            "  rates.png       body yaw rate r against the Euler rates (paper fig. 6)\n"
            "  potential.png   V and the clearance over time\n"
            "  (the figures as .pdf or .svg with --format)\n"
            "  viewer.html     with --html: the interactive 3D viewer (see 'dipolarnav view')\n"
            "A fleet of two or more ([[vehicles]] or a [fleet] generator, docs/fleet.md), or\n"
            "any scenario with --engine fleet or reference, writes instead:\n"
            "  trajectory.csv  one row per (sample, vehicle): t, vehicle, active, x, y, z, bank,\n"
            "                  elevation, azimuth, u, w1, w2, w3, potential (and .parquet)\n"
            "  summary.json    the fleet's outcome and metrics, and a list of every vehicle's\n"
            "  scenario.toml   the fleet as run (one vehicle: the short way)\n"
            "  paths.png       every vehicle's path, starts and goals marked\n"
            "  separation.png  the closest pair's gap over time, with the contact line\n"
            "  viewer.html     with --html: every vehicle moving on one time slider (see\n"
            "                  'dipolarnav view')\n"
            "A folder holding another run's results or other files is refused (--force); a "
            "previous run of the same scenario name is replaced, with a note on stderr if its "
            "scenario differs (other --set values, another duration)."),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_scenario_argument(run, optional=True,
                           winning_options="--duration, --time-step and --field")
    run.add_argument("--out", metavar="DIR", type=Path, default=None,
                     help="output folder (default: dipolarnav-out/<scenario name>): new, empty "
                          "or a previous run of the same scenario, which is replaced")
    run.add_argument("--force", action="store_true",
                     help="write into --out even if it holds another run's results or other "
                          "files (the run's own files are replaced, the others kept)")
    run.add_argument("--duration", metavar="SECONDS", type=_positive_float,
                     help="override the simulated time limit")
    run.add_argument("--time-step", metavar="SECONDS", type=_positive_float,
                     help="override the RK4 step")
    run.add_argument("--record-every", metavar="N", type=_positive_int, default=1,
                     help="record every N-th step (default 1: all) in trajectory.csv and the "
                          "figures; the metrics always use every step")
    run.add_argument("--field", choices=FIELD_KINDS, default=None,
                     help="override the scenario's field: 'dipolar' (the paper's) or 'classic' "
                          "(Koditschek-Rimon, no dipole term: H = 1), under the same law")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.add_argument("--format", choices=IMAGE_FORMATS, default="png", dest="image_format",
                     help="file type of the figures (default png)")
    run.add_argument("--no-locate-switches", action="store_true",
                     help="plain RK4: do not locate the law's switches inside steps")
    run.add_argument("--no-refine-steps", action="store_true",
                     help="plain fixed steps: do not retake a step that moves further than half "
                          "its clearance (or a quarter of its distance to the goal) in halves "
                          "(a fleet: half its room, for the whole fleet; the reference engine "
                          "never retakes a step)")
    _add_progress_option(run, ", for runs of more than 50 000 steps")
    run.add_argument("--quiet", action="store_true",
                     help="print nothing but errors and the warnings that say a result may "
                          "be wrong (a given k not certified, a failed numerical check), "
                          "one line each")
    run.add_argument("--engine", type=_run_engine, default=None,
                     metavar="{" + ",".join(RUN_ENGINE_NAMES) + "}",
                     help="dn.simulate's engines: auto (default): the per-run kernel for one "
                          "vehicle, the fleet kernel for a fleet; kernel: the per-run kernel "
                          "(one vehicle); fleet: the fleet kernel, one vehicle too (as a fleet "
                          "sweep flies it); reference: the fleet kernel's plain NumPy "
                          "reference (slow, O(N^2): for checks); compiled: auto's old name. "
                          "Not with --from-sweep (its run flies on the sweep's engine)")
    anim = run.add_argument_group("animation")
    anim.add_argument("--animate", metavar="FILE", type=Path,
                      help="also render the flight in 3D (vehicle glyph with its attitude, path "
                           "so far, time) to FILE.gif, or FILE.mp4 when ffmpeg is on PATH")
    anim.add_argument("--fps", metavar="N", type=_positive_float, default=20.0,
                      help="frames per second of the animation (default 20)")
    anim.add_argument("--animation-length", metavar="SECONDS", type=_positive_float, default=10.0,
                      help="length of the animation (default 10 s; fps x length frames)")
    anim.add_argument("--animation-timing", choices=("path", "time"), default="path",
                      help="space the frames evenly along the path (default: the vehicle moves "
                           "at a steady pace on screen) or evenly in simulated time")

    fld = sub.add_parser(
        "field", help="draw level sets of V and streamlines of -grad V on a plane",
        description=(
            "Draw the dipolar navigation function of a scenario on an axis-aligned plane: "
            "filled level sets of V, streamlines of the in-plane part of -grad V (direction "
            "only), the sections of the obstacles (and grown by the vehicle radius) and of the "
            "workspace boundary, the goal and the in-plane part of the dipole axis n."))
    _add_scenario_argument(fld)
    fld.add_argument("--plane", metavar="AXIS=VALUE", type=_plane, default=None,
                     help="the plane, such as z=0, x=5 or y=-3.5 (default: z through the goal)")
    fld.add_argument("--out", metavar="FILE", type=Path, default=None,
                     help="image file, .png (or .pdf, .svg) (default: "
                          "dipolarnav-out/<scenario name>/field-<plane>.png)")
    fld.add_argument("--resolution", metavar="N", type=_positive_int, default=200,
                     help="grid points along each side (default 200)")
    fld.add_argument("--levels", metavar="N", type=_positive_int, default=14,
                     help="number of level sets (default 14: round values, some fixed, the "
                          "rest spaced by area)")
    fld.add_argument("--extent", metavar=("A_MIN", "A_MAX", "B_MIN", "B_MAX"), type=float,
                     nargs=4, default=None,
                     help="window on the plane along its two axes (x, y for z=...; x, z for "
                          "y=...; y, z for x=...) (default: the section of the workspace)")
    fld.add_argument("--dpi", metavar="N", type=_positive_int, default=110,
                     help="resolution of the image (default 110)")

    run.add_argument("--html", action="store_true",
                     help="also write viewer.html, the interactive 3D viewer of the run")
    run.add_argument("--from-sweep", metavar="DIR", type=Path, default=None,
                     help="run one run of the sweep in DIR (its scenario rebuilt from "
                          "DIR/sweep.toml and DIR/base.toml), with --run, instead of SCENARIO; "
                          "prints what the sweep recorded for it beside what it gets now")
    run.add_argument("--run", metavar="ID", type=_non_negative_int, default=None, dest="run_id",
                     help="with --from-sweep: the run id (as in the results and failures.csv)")

    swp = sub.add_parser(
        "sweep", help="run a parameter sweep (SWEEP.toml) into a folder of results",
        description=(
            "Run every run of a sweep file (a base scenario, a grid of values, random draws, "
            "random worlds and starts, replicates; see docs/sweeps.md) and write into "
            "DIR: sweep.toml, base.toml, manifest.json, results/part-NNNNNN.parquet (one row "
            "per run, one file per chunk of runs) and the summary. Every run's scenario is "
            "checked before any is simulated. Ctrl-C keeps the finished chunks; --resume "
            "continues without recomputing or duplicating a run.\n\n"
            "exit codes: 0 the sweep completed (whatever its runs did: the summary reports "
            "them); 2 bad input (an invalid sweep file, a run whose scenario cannot be built, "
            "an unusable --out or one another sweep is writing, a different sweep in DIR on "
            "--resume, Dask missing, no Dask scheduler at --scheduler; or the sweep stopped "
            "with no computed run lost: a read-only folder, a dead Dask cluster); 1 the sweep "
            "stopped and computed runs were lost (a full disk: the message says how many); "
            "130 interrupted (the finished chunks are kept). A stopped sweep prints the "
            "command that continues it. --resume verifies every part against its checksum "
            "and computes the runs of a damaged one again."),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    swp.add_argument("design", metavar="SWEEP.toml", nargs="?", default=None,
                     help="the sweep file (with --resume it may be left out: DIR/sweep.toml)")
    swp.add_argument("--out", metavar="DIR", type=Path, required=True,
                     help="output folder (new or empty, or with --resume the sweep's folder)")
    swp.add_argument("--resume", action="store_true",
                     help="continue the sweep in DIR: keep the chunks written, run the others")
    swp.add_argument("--workers", metavar="N", type=_positive_int, default=None,
                     help="threads for local execution (default: all CPUs)")
    where = swp.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run on a Dask cluster (tcp://host:8786), one task per chunk; "
                            "needs pip install 'dipolarnav[cluster]'")
    where.add_argument("--local-cluster", metavar="N", type=_positive_int, default=None,
                       help="start a local Dask cluster of N worker processes for the sweep")
    _add_progress_option(swp)
    swp.add_argument("--quiet", action="store_true", help="print nothing but errors")

    view = sub.add_parser(
        "view", help="write the interactive 3D viewer (HTML) of a finished run",
        description=(
            "Rebuild a finished run from its output folder (trajectory.csv, summary.json, "
            "scenario.toml, as 'dipolarnav run' writes them) and write one self-contained HTML "
            "file: the 3D path, obstacles, workspace boundary, start and goal, attitude glyphs, "
            "a time slider moving the vehicle, and V, clearance, u and the rates over time. A "
            "fleet's folder (its scenario.toml a fleet file) gives the fleet's page, as 'run "
            "FLEET.toml --html' writes it: every vehicle on one time slider, the closest "
            "pair's gap and the vehicle counts over time. It opens offline (Plotly's "
            "JavaScript is embedded)."))
    view.add_argument("directory", metavar="DIR", type=Path, help="output folder of a run")
    view.add_argument("--out", metavar="FILE", type=Path, default=None,
                      help="the HTML file to write (default: DIR/viewer.html)")

    check = sub.add_parser(
        "check", help="search for spurious minima of V: is k large enough?",
        description=(
            "Search free space for the critical points of the scenario's potential V: Newton's "
            "method with the analytic Hessian from many starts (seeded random points and shells "
            "around each obstacle), each critical point classified by the Hessian's "
            "eigenvalues. Prints every critical point found: the goal, spurious minima, "
            "saddles. With --find-k, tries k over a grid (ascending) and reports the smallest "
            "for which the goal is the only minimum found. A numerical search, not a proof.\n\n"
            "exit codes: 0 the goal is the only minimum found (with --find-k: a k of the grid "
            "was found); 1 spurious minima were found (with --find-k: no k of the grid "
            "works); 2 bad input."),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_scenario_argument(check)
    check.add_argument("--find-k", action="store_true",
                       help="find the smallest k of the grid for which the goal is the only "
                            "minimum found")
    check.add_argument("--k-grid", metavar="K1,K2,...", type=_k_list, default=None,
                       help="the k values --find-k tries (default "
                            f"{','.join(f'{k:g}' for k in DEFAULT_K_GRID)})")
    check.add_argument("--starts", metavar="N", type=_positive_int, default=1000,
                       help="random Newton starts per k (default 1000; structured starts "
                            "around the obstacles come on top)")
    check.add_argument("--seed", metavar="S", type=_non_negative_int, default=0,
                       help="seed of the random starts (default 0)")
    check.add_argument("--max-iterations", metavar="N", type=_positive_int, default=None,
                       help="Newton iterations at most (default max(100, 25 k): larger k "
                            "needs more, V being flatter far from the goal)")
    check.add_argument("--json", metavar="FILE", type=Path, default=None,
                       help="also write everything found as JSON to FILE")
    _add_progress_option(check, ", for --find-k or at least 5000 starts")

    val = sub.add_parser(
        "validate", help="check scenario or sweep files: valid, or every problem on its own line",
        description=(
            "Check scenario files (or built-in names) without running them: each is read "
            "strictly (unknown keys, types, finite numbers, positive values, angles) and then "
            "checked as a whole (obstacles disjoint and inside the workspace, start and goal "
            "in free space). A sweep file (one with replicates, [grid], [random_world] ...) is "
            "read as 'dipolarnav sweep' reads it and every run's scenario is built. Prints "
            "'FILE: valid (...)' for each valid one, and every problem of the others on its "
            "own line on stderr.\n\n"
            "exit codes: 0 all valid; 2 any invalid."),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    val.add_argument("files", metavar="FILE", nargs="+",
                     help=f"a .toml scenario or sweep file, or a built-in name "
                          f"({', '.join(scenarios.NAMES)})")
    _add_set_option(val)

    schema = sub.add_parser(
        "schema", help="print the JSON Schema of the scenario format",
        description=(
            "Print (or write) the JSON Schema (draft 2020-12) of the TOML scenario format, "
            "generated from the same definition that the reader uses. It covers structure and "
            "types; the rules that relate several values (overlaps, free space) only "
            "'dipolarnav validate' checks. The repository's copy is docs/scenario.schema.json."))
    schema.add_argument("--out", metavar="FILE", type=Path, default=None,
                        help="write the schema to FILE instead of printing it")

    show = sub.add_parser("scenario", help="print a built-in scenario or fleet as a TOML file",
                          description="Print a built-in scenario in the TOML scenario format, "
                                      "a starting point for your own: 'paper' (one vehicle), "
                                      "or a fleet file: 'antipodal' (8 vehicles swapping "
                                      "places through the centre) or 'random-fleet' (12 "
                                      "vehicles among 4 random obstacles).")
    show.add_argument("name", choices=sorted(scenarios.NAMES) + sorted(FLEET_TEMPLATES))
    return parser


def _load_any(spec: str, settings: list[str] | tuple[str, ...] = ()) -> Scenario:
    """A built-in scenario, a scenario file or a fleet file, with the --set assignments
    applied."""
    if spec in scenarios.NAMES:
        scenario = scenarios.by_name(spec)
        if not settings:
            return scenario
        return parse_with_settings(scenario_to_data(scenario), settings, source=spec)
    path = Path(spec)
    if path.suffix.lower() != ".toml" and not path.exists():
        raise DipolarNavError(
            f"{spec}: not a built-in scenario ({', '.join(scenarios.NAMES)}) nor a .toml file")
    return parse_with_settings(read_scenario_data(path), settings, source=str(path))


def _load(spec: str, settings: list[str] | tuple[str, ...] = (), *,
          command: str = "") -> Scenario:
    """A built-in scenario or a single-vehicle scenario file (a fleet file is refused by
    the commands that take one vehicle)."""
    scenario = _load_any(spec, settings)
    if scenario.n > 1:
        raise DipolarNavError(f"{spec}: a fleet file ({scenario.n} vehicles); 'dipolarnav "
                              f"{command}' takes one vehicle's scenario (a fleet runs with "
                              f"'dipolarnav run', checks with 'dipolarnav validate')")
    return scenario


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _is_sweep_file(spec: str) -> bool:
    """A file whose top-level keys are a sweep's (``replicates``, ``[grid]`` ...), not a
    scenario's: ``validate`` checks it as a sweep."""
    from .experiments._sweep_design import SWEEP_KEYS

    path = Path(spec)
    if spec in scenarios.NAMES or not path.is_file():
        return False
    try:
        data = parse_toml(read_text_file(path), source=spec)
    except (OSError, UnicodeDecodeError, ScenarioError):
        return False  # the scenario reader reports it
    sweep_only = set(SWEEP_KEYS) - {"name", "description"}
    return bool(sweep_only & set(data)) and not {"world", "start"} & set(data)


def _validate_sweep(spec: str, settings: list[str]) -> None:
    from .experiments._sweep_design import SweepDesign

    if settings:
        raise DipolarNavError(f"{spec}: --set applies to scenario files, not to a sweep file "
                              f"(put fixed values in its [set] table)")
    design = SweepDesign.from_file(spec)
    t = time.perf_counter()
    design.check_runs()
    built = ("every run's scenario" if design.replicates_differ
             else "each point's scenario (its replicates are the same scenario)")
    later = ""
    if design.runs_checked < design.runs_to_check:  # issue 30: the others as their chunks run
        built = (f"the first {design.runs_checked} of {design.runs_to_check} "
                 f"{'runs' if design.replicates_differ else 'points'}' scenarios")
        later = "; every value checked, the other runs are built as their chunks run"
    kind = "fleet sweep" if design.is_fleet else "sweep"
    print(f"{spec}: valid {kind} (name {design.name!r}, {_count(design.n_runs, 'run')}: "
          f"{_count(design.n_points, 'point')} x {_count(design.replicates, 'replicate')}; "
          f"{built} built in {time.perf_counter() - t:.2f} s{later})")


def _validate(args: argparse.Namespace) -> int:
    ok = True
    for spec in args.files:
        try:
            if _is_sweep_file(spec):
                _validate_sweep(spec, args.settings)
                continue
            s = _load_any(spec, args.settings)
        except DipolarNavError as err:
            ok = False
            for line in str(err).splitlines():
                where = "" if line.startswith(f"{spec}:") else f"{spec}: "
                print(f"dipolarnav: error: {where}{line}", file=sys.stderr)
            continue
        fleet = s.n > 1
        print(f"{spec}: {_validity(s)}")
        if s.k_source == "auto":
            print(f"{spec}: {s.k_summary() if fleet else s.k_certificate().summary()}")
        _warn_uncertified_k(s, spec)
        flat = None if fleet else s.flat_field_warning()  # a fleet has no such check (yet)
        if flat is not None:
            print(f"dipolarnav: warning: {spec}: {flat}", file=sys.stderr)
    return EXIT_OK if ok else EXIT_BAD_INPUT


def _validity(s: Scenario) -> str:
    """``validate``'s line for a valid scenario or fleet."""
    field = f"{s.field_kind} field k = {_k_text(s)}"
    if s.field_kind == "dipolar":
        field += f", eps = {s.eps:g}"
    obstacles = _count(len(s.world.obstacles), "obstacle")
    steps = f"{s.n_steps} steps of {s.time_step:g} s"
    if s.n == 1:
        return (f"valid (name {s.name!r}, {obstacles}, {field}, {steps}; recording every step "
                f"takes {_megabytes(recording_bytes(s.n_steps, 1))})")
    return (f"valid fleet (name {s.name!r}, {_count(s.n, 'vehicle')}, {obstacles}, {field}"
            f"{_law_text(s)}, sensing radius {s.sensing_radius:g}, coordination "
            f"{s.coordination}; {steps}; recording every step takes at most "
            f"{_megabytes(recording_bytes(s.n_steps, 1, runs=s.n))})")


def _law_text(s: Scenario) -> str:
    """``, vector law`` for another law than the paper's (nothing for the paper's)."""
    return "" if s.law == "paper" else f", {s.law} law"


def _k_text(s: Scenario) -> str:
    """``4``, or ``auto (8)`` for ``k = "auto"`` (the certified ``k``; a fleet's vehicles'
    flown ``k``, ``auto (2 to 8)`` when they differ)."""
    if s.k_source == "given":
        return f"{s.k:g}"
    ks = [float(k) for k in s.resolved_ks]
    low, high = min(ks), max(ks)
    return f"auto ({low:g})" if low == high else f"auto ({low:g} to {high:g})"


def _warn_uncertified_k(s: Scenario, spec: str) -> None:
    """One line on stderr if the given ``k`` is not certified for one vehicle's goal or for
    some of a fleet's (:func:`~dipolarnav.scenarios._k_warning.uncertified_k_warning`, the
    criterion ``sweep`` uses too)."""
    warning = uncertified_k_warning(s)
    if warning is not None:
        print(f"dipolarnav: warning: {spec}: {warning}", file=sys.stderr)


def _megabytes(n: int) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


@contextlib.contextmanager
def _writing(option: str, what: str = "it"):
    """An :class:`OSError` inside as one line naming the option that gave the path
    (``--out DIR: cannot write there (Permission denied)``)."""
    try:
        yield
    except OSError as err:
        raise DipolarNavError(f"{option}: cannot write {what} ({err.strerror})") from None


@contextlib.contextmanager
def _naming(prefix: str):
    """A library error inside with ``prefix`` before it: the option that gave the value
    (``--animate ``, ``--plane z=0: ``)."""
    try:
        yield
    except DipolarNavError as err:
        raise DipolarNavError(f"{prefix}{err}") from None


def _schema(args: argparse.Namespace) -> int:
    text = json_schema_text()
    if args.out is None:
        sys.stdout.write(text)
        return EXIT_OK
    with _writing(f"--out {args.out}"):
        args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return EXIT_OK


def _summary(traj) -> list[str]:
    """``run``'s lines on the run (before the line of the files written): one vehicle's
    status, clearance, Lyapunov check, errors and rates, or a fleet's outcome and table."""
    s, m = traj.scenario, traj.metrics
    if traj.is_fleet:
        return [f"{s.name} ({_count(s.n, 'vehicle')}, {s.field_kind} field{_law_text(s)}, "
                f"coordination {s.coordination}, sensing radius {s.sensing_radius:g}): "
                f"{m['outcome']} - {traj.message}",
                *(f"  {line}" if line else "" for line in traj.table().splitlines())]
    inc = m["max_potential_increase"]
    if m["lyapunov_check"] != "passed":
        lyap = m["lyapunov_check"]
    elif inc < 0:
        lyap = "passed, V fell at every step"
    else:
        lyap = f"passed, largest step-to-step increase of V {inc:.3g}"
    return [
        f"{s.name} ({s.field_kind} field{_law_text(s)}): {m['status']} - {m['message']}",
        *([f"  field.k = \"auto\": {m['k_certificate']}"] if m.get("k_certificate") else []),
        f"  min clearance {m['min_clearance']:.4g} (to {m['min_clearance_to']}), "
        f"path length {m['path_length']:.4g}, u sign changes {m['u_sign_changes']}",
        f"  Lyapunov check: {lyap}",
        f"  final errors: position {m['final_position_error']:.3f}; bank "
        f"{m['final_bank_error']:+.3f}, elevation {m['final_elevation_error']:+.3f}, azimuth "
        f"{m['final_azimuth_error']:+.3f}, heading {m['final_heading_error']:.3f} rad",
        *([f"  at arrival (t = {m['time_to_goal']:.2f} s): bank {m['arrival_bank_error']:+.3f}, "
           f"heading {m['arrival_heading_error']:.3f} rad"]
          if not s.stop_at_goal and m["arrival_heading_error"] is not None else []),
        f"  RMS rates [rad/s]: body yaw r {m['rms_yaw_rate']:.3g}; w1 {m['rms_w1']:.3g}, "
        f"w2 {m['rms_w2']:.3g}, w3 {m['rms_w3']:.3g}; peak |r| {m['peak_yaw_rate']:.3g}, "
        f"peak speed {m['peak_speed']:.4g}",
        f"  {m['steps']} RK4 steps of {m['time_step']:g} s in {m['wall_time']:.2f} s",
    ]


def _status(traj) -> str:
    """A run's status (one vehicle's) or outcome (a fleet's)."""
    return (traj.outcome if traj.is_fleet else traj.status).value


#: What ``run --from-sweep`` compares with the sweep's record: one vehicle's, a fleet's.
RECORDED = ("status", "success", "time_to_goal", "min_clearance", "final_position_error",
            "steps")
FLEET_RECORDED = ("outcome", "trusted", "reached", "vehicles_touched", "n_collisions",
                  "deadlock", "min_separation", "makespan", "steps")


def _compare_recorded(traj, recorded: dict | None, args: argparse.Namespace) -> str:
    """What a sweep recorded for a run beside what the run gives now."""
    where = f"sweep {args.from_sweep} run {args.run_id}"
    if recorded is None:
        return f"{where}: not recorded yet (its chunk is not written); now {_status(traj)}"
    if traj.is_fleet:
        from .experiments._fleet_sweep import fleet_row

        names, now = FLEET_RECORDED, fleet_row(traj, "")
    else:
        names = RECORDED
        now = {"status": traj.status.value, "success": traj.success,
               **{n: traj.metrics[n] for n in names[2:]}}
    same = all(recorded.get(n) == now[n] for n in names)
    lines = [f"{where}: {'the same as recorded' if same else 'DIFFERS from the record'}",
             f"  {'':22} {'recorded':>22} {'now':>22}"]
    lines += [f"  {n:22} {recorded.get(n)!s:>22} {now[n]!s:>22}" for n in names]
    return "\n".join(lines)


def _run_scenario(args: argparse.Namespace) -> tuple[Scenario, dict | None, bool]:
    """The scenario of ``run``: SCENARIO, or a run of a sweep (with what the sweep recorded,
    and whether it is a fleet sweep's run, flown on the fleet kernel even for one vehicle)."""
    if args.from_sweep is None:
        if args.run_id is not None:
            raise DipolarNavError("--run: only with --from-sweep DIR")
        if args.scenario is None:
            raise DipolarNavError("SCENARIO: required (a built-in name or a .toml file), or "
                                  "--from-sweep DIR --run ID")
        return _load_any(args.scenario, args.settings), None, False
    if args.settings:
        raise DipolarNavError("--set: not with --from-sweep (a sweep's run is reproduced as "
                              "recorded; use --duration or --time-step to vary it)")
    if args.engine is not None:
        raise DipolarNavError(f"--engine {args.engine}: not with --from-sweep (a sweep's run is "
                              f"flown on the engine the sweep flew it on, to compare with "
                              f"its record)")
    if args.scenario is not None:
        raise DipolarNavError(f"{args.scenario}: give SCENARIO or --from-sweep, not both")
    if args.run_id is None:
        raise DipolarNavError("--from-sweep: needs --run ID")
    from .experiments._sweep import run_recorded

    return run_recorded(args.from_sweep, args.run_id)


def _run(args: argparse.Namespace) -> int:
    """``run``: simulate one vehicle or a fleet (:func:`dipolarnav.simulate`), write its
    results, and say what it gave (for a run of a sweep, beside what the sweep recorded)."""
    scenario, recorded, fleet_sweep = _run_scenario(args)
    # One vehicle runs on the per-run kernel; a fleet, or one vehicle on the reference
    # engine (the fleet kernel's NumPy twin) or of a fleet sweep (which flew it on the fleet
    # kernel), on the fleet engines.
    engine = RUN_ENGINES[args.engine or "auto"]
    if engine == "kernel" and scenario.n > 1:
        raise DipolarNavError(f"--engine {args.engine}: flies one vehicle; this fleet has "
                              f"{scenario.n} (use --engine fleet, or auto)")
    fleet = scenario.n > 1 or engine in ("fleet", "reference") or fleet_sweep
    if fleet and args.no_locate_switches:
        raise DipolarNavError("--no-locate-switches: only for one vehicle on the per-run "
                              "kernel (--engine auto or kernel; a fleet's RK4 steps never "
                              "locate the law's switches: the fields are coupled)")
    changes = {key: value for key, value in (("duration", args.duration),
                                             ("time_step", args.time_step),
                                             ("field_kind", args.field)) if value is not None}
    if changes:
        scenario = scenario.replace(**changes)
    out = args.out if args.out is not None else Path("dipolarnav-out") / _folder_name(scenario.name)
    _prepare_out(out, scenario, args)
    # What draws the results, imported before the simulation (a long one must not end in a
    # missing module): Matplotlib and Plotly only when they are wanted.
    save_figures = None if args.no_figures else _figure_writer(fleet, args.image_format)
    write_html = animate = None
    if args.html:
        from .figures.viewer import write_html
    if args.animate is not None:
        from .figures._animation import animate
    progress = _progress(args)
    traj = _simulate(scenario, args, progress, fleet)
    _warn_uncertified_k(scenario, scenario.name)  # after simulate's own warnings
    with _writing(f"--out {out}", "the results"):
        wrote = write_run_folder(traj, out, scenario_to_toml(scenario))
        if save_figures is not None:
            wrote += save_figures(traj, out)
        if write_html is not None:
            wrote.append(Path(write_html(traj, out / VIEWER_FILE)).name)
    if animate is not None:
        _write_animation(animate, traj, args, progress)
    if not args.quiet:
        print("\n".join([*_summary(traj), f"  wrote {', '.join(wrote)} to {out}"]))
        if args.from_sweep is not None:
            print(_compare_recorded(traj, recorded, args))
        if args.animate is not None:
            print(_animation_line(args))
    if not traj.trusted:  # one vehicle's Lyapunov check, or a fleet's step check, failed
        check = "step check" if traj.is_fleet else "Lyapunov check"
        verdict = (f"its outcome {_status(traj)} is not trusted" if traj.is_fleet
                   else "the result is a numerical artefact")
        key = "step_check" if traj.is_fleet else "lyapunov_check"
        print(f"dipolarnav: warning: {check} {traj.metrics[key]}; {verdict} (exit code 1)",
              file=sys.stderr)
    elif args.quiet and not traj.success:  # one line for the exit code, as users expect
        _quiet_failure(_status(traj), traj.metrics.get("message"), out)
    return EXIT_OK if traj.success else EXIT_NOT_REACHED


def _simulate(scenario: Scenario, args: argparse.Namespace, progress, fleet: bool):
    """:func:`dipolarnav.simulate` with ``run``'s options, on the fleet engines if ``fleet``;
    a fleet's messages name the options that gave the values (``--record-every 1: recording
    every step ...``)."""
    engine = args.engine or "auto"
    # A fleet sweep's run of one vehicle: the fleet kernel, which the sweep flew it on.
    name = "fleet" if fleet and RUN_ENGINES[engine] == "auto" and scenario.n == 1 \
        else RUN_ENGINES[engine]
    try:
        # A fleet file has refused --no-locate-switches already; --no-refine-steps is the
        # fleet kernel's refine_steps=False (the reference engine never refines: a no-op).
        return simulate(scenario, engine=name, record_every=args.record_every,
                        locate_switches=False if args.no_locate_switches else None,
                        refine_steps=not args.no_refine_steps, progress=progress)
    except ScenarioError as err:
        if not fleet and args.engine is None:
            raise  # the per-run kernel's messages name the option already
        options = {"engine": f"--engine {engine}",
                   "record_every": f"--record-every {args.record_every}"}
        lines = []
        for line in err.problems:
            key, sep, rest = line.partition(": ")
            lines.append(f"{options[key]}: {rest}" if key in options and sep else line)
        raise ScenarioError(lines) from None


def _figure_writer(fleet: bool, image_format: str):
    """What writes a run folder's figures and gives their file names: one vehicle's
    trajectory, history, rates and potential, a fleet's paths and separation (imported
    here: Matplotlib only when figures are wanted)."""
    if fleet:
        from .figures._fleet import save_fleet_figures

        return lambda traj, out: [p.name for p in save_fleet_figures(
            traj, out, formats=(image_format,))]
    from .figures.plotting import save_figures

    return lambda traj, out: [p.name for p in save_figures(
        traj, out, image_format=image_format).values()]



def _quiet_failure(status: str, message: str | None, out: Path) -> None:
    """``run --quiet``'s one line on stderr for a run that did not succeed (exit code 1)."""
    print(f"dipolarnav: {status}: {message or status}; results in {out} (exit code 1)",
          file=sys.stderr)


def _prepare_out(out: Path, scenario: Scenario, args: argparse.Namespace) -> None:
    """Fail before simulating if the results cannot be written, or would mix with others;
    and if the animation cannot be written. A previous run of a scenario of the same name
    but different (another ``--set``, another duration) is replaced with one line on stderr
    saying so (not with ``--quiet``); a scenario of another name is refused unless
    ``--force``."""
    previous = _previous_scenario_text(out)
    prepare_run_folder(out, scenario.name, force=args.force)
    if previous is not None and previous != scenario_to_toml(scenario) and not args.quiet \
            and _scenario_of(previous) != scenario:  # a fleet of one now written the short way
        print(f"dipolarnav: note: --out {out}: replacing the results of a different run "
              f"(its scenario.toml differs from this one's)", file=sys.stderr)
    with _writing(f"--out {out}", "there"):
        probe = out / ".dipolarnav-write-test"
        probe.write_text("")
        probe.unlink()
    if args.animate is not None:
        from .figures._animation import check_animation_path  # Matplotlib only when wanted

        with _naming("--animate "):
            check_animation_path(args.animate)


def _previous_scenario_text(out: Path) -> str | None:
    """The ``scenario.toml`` of a previous run in ``out`` (None if there is none)."""
    try:
        return (out / "scenario.toml").read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def _scenario_of(text: str) -> Scenario | None:
    """The scenario a previous run's ``scenario.toml`` holds (None if it is not readable)."""
    try:
        return parse_scenario(parse_toml(text, source="scenario.toml"))
    except DipolarNavError:
        return None


def _write_animation(animate, traj, args: argparse.Namespace, progress) -> None:
    """``run --animate``: the run's (or fleet's) animation, its errors naming the option."""
    with _naming("--animate "):
        animate(traj, args.animate, fps=args.fps, length=args.animation_length,
                timing=args.animation_timing, progress=progress)


def _animation_line(args: argparse.Namespace) -> str:
    frames = max(2, round(args.fps * args.animation_length))
    return f"  wrote the animation {args.animate} ({frames} frames at {args.fps:g} fps)"


def _field(args: argparse.Namespace) -> int:
    from .figures._field_figure import Plane, field_figure  # Matplotlib only when a figure is wanted

    scenario = _load(args.scenario, args.settings, command="field")
    plane = args.plane if args.plane is not None else Plane("z", float(scenario.goal.position[2]))
    with _naming(f"--plane {plane}: "):
        plane.check(scenario)
    if args.extent is not None:
        e = args.extent
        if not all(math.isfinite(v) for v in e) or e[0] >= e[1] or e[2] >= e[3]:
            raise DipolarNavError(f"--extent {' '.join(f'{v:g}' for v in e)}: must be finite "
                                  f"with A_MIN < A_MAX and B_MIN < B_MAX")
    out = args.out
    if out is None:
        out = Path("dipolarnav-out") / _folder_name(scenario.name) / f"field-{plane.axis}{plane.offset:g}.png"
    try:
        fig = field_figure(scenario, plane, resolution=args.resolution, levels=args.levels,
                           extent=args.extent)
    except DipolarNavError as err:  # name the option that gave the value
        key, _, rest = str(err).partition(": ")
        given = {"resolution": f"{args.resolution}",
                 "extent": " ".join(f"{v:g}" for v in args.extent or ())}
        if key not in given:
            raise
        raise DipolarNavError(f"--{key} {given[key]}: {rest}") from None
    ext = out.suffix.lower().lstrip(".")
    if ext not in fig.canvas.get_supported_filetypes():
        known = ", ".join(f".{e}" for e in sorted(fig.canvas.get_supported_filetypes()))
        raise DipolarNavError(f"--out {out}: unknown image format {ext or '(no extension)'!r} "
                              f"(known: {known})")
    width, height = (float(x) * args.dpi for x in fig.get_size_inches())
    if max(width, height) > MAX_PIXELS:  # before the image is allocated (std::bad_alloc)
        raise DipolarNavError(f"--dpi {args.dpi}: the figure would be {width:.3g} x {height:.3g} "
                              f"pixels; at most {MAX_PIXELS} along a side (--dpi "
                              f"{int(MAX_PIXELS / max(fig.get_size_inches()))} or less)")
    with _writing(f"--out {out}", "the figure"):
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=args.dpi)
    print(f"wrote {out}")  # as the other commands say what they wrote
    return EXIT_OK


#: Most pixels along a side of an image ``field`` writes (Agg's own limit is 2^16).
MAX_PIXELS = 20_000


def _view(args: argparse.Namespace) -> int:
    traj = load_run(args.directory)  # one vehicle's run or a fleet's: the viewer draws both
    from .figures.viewer import write_html  # Plotly only when wanted

    target = args.out if args.out is not None else args.directory / VIEWER_FILE
    with _writing(f"--out {target}", "there"):
        path = Path(write_html(traj, target))
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, opens offline in a browser)")
    return EXIT_OK


def _check(args: argparse.Namespace) -> int:
    if args.k_grid is not None and not args.find_k:
        raise DipolarNavError("--k-grid: only with --find-k")
    scenario = _load(args.scenario, args.settings, command="check")
    if args.json is not None and not args.json.parent.is_dir():
        raise DipolarNavError(f"--json {args.json}: no such folder {args.json.parent}")
    from .model._critical import MAX_STARTS

    if args.starts > MAX_STARTS:  # before the scenario's search allocates them
        raise DipolarNavError(f"--starts {args.starts}: more than the {MAX_STARTS} random starts "
                              f"a search holds in memory")
    options = dict(starts=args.starts, seed=args.seed, max_iterations=args.max_iterations,
                   progress=args.progress)
    if args.find_k:
        search = find_k(scenario, grid=args.k_grid or DEFAULT_K_GRID, **options)
        report = {"scenario": scenario.name, "find_k": search.to_dict()}
        last = search.results[-1]
        text = "\n".join([f"{scenario.name}: critical points for k = {last.field.k:g}",
                          last.table(), "", "tried:"]
                         + [f"  {r.summary()}" for r in search.results] + [search.summary()])
        ok = search.k is not None
    else:
        found = critical_points(scenario.field(), **options)
        report = {"scenario": scenario.name, "search": found.to_dict()}
        text = f"{scenario.name}: critical points for k = {_k_text(scenario)}\n{found.table()}"
        if scenario.k_source == "auto":
            text += f"\nfield.k = \"auto\": {scenario.k_certificate().summary()}"
        if not found.goal_is_only_minimum:
            text += ("\nspurious minima found: a larger k may remove them "
                     "(dipolarnav check SCENARIO --find-k)")
        ok = found.goal_is_only_minimum
    if args.json is not None:
        with _writing(f"--json {args.json}"):
            args.json.write_text(json.dumps(report, indent=2) + "\n")
    print(text)
    return EXIT_OK if ok else EXIT_NOT_REACHED


class _WarningLines(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"dipolarnav: {record.levelname.lower()}: {record.getMessage()}"


def _log_to_stderr(quiet: bool) -> logging.Handler:
    """The project's log (its notes, Dask's lines routed into it) on stderr, one line each;
    with --quiet only errors and the warnings that say a result may be wrong (a given ``k``
    not certified: :data:`~dipolarnav.experiments._sweep.RESULT_WARNING`), as ``run
    --quiet`` prints them."""
    from .experiments._sweep import RESULT_WARNING

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_WarningLines())
    if quiet:
        handler.addFilter(lambda record: record.levelno >= logging.ERROR
                          or getattr(record, RESULT_WARNING, False))
    logger = logging.getLogger("dipolarnav")
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    logger.propagate = False
    return handler


def _sweep(args: argparse.Namespace) -> int:
    handler = _log_to_stderr(args.quiet)
    try:
        return _sweep_logged(args)
    finally:
        logging.getLogger("dipolarnav").removeHandler(handler)


def _sweep_logged(args: argparse.Namespace) -> int:
    from .experiments._sweep import SweepDesign, run_sweep

    design = args.design
    if design is not None:
        design = SweepDesign.from_file(design)
        if not args.quiet:
            print(f"sweep {design.name}: {_count(design.n_runs, 'run')} "
                  f"({_count(design.n_points, 'point')} x {_count(design.replicates, 'replicate')}) "
                  f"in {_count(design.n_chunks, 'chunk')} of {design.chunk_size}, into {args.out}",
                  flush=True)
    progress = _progress(args)
    result = run_sweep(args.design, args.out, resume=args.resume,
                       workers=args.workers, scheduler=args.scheduler,
                       local_cluster=args.local_cluster, progress=progress)
    if not args.quiet:
        rate = result.runs_computed / result.wall_time if result.wall_time > 0 else 0.0
        kept = result.runs_written - result.runs_computed
        print(f"ran {result.runs_computed} runs in {result.wall_time:.1f} s ({rate:.0f} runs/s)"
              + (f"; {kept} were already written" if kept else "")
              + f"; results in {args.out / 'results'}")
        if result.summary:
            print(result.summary)
    return EXIT_OK


#: The fleet templates of ``dipolarnav scenario``: name -> file in the package's data.
FLEET_TEMPLATES = {"antipodal": "antipodal.toml", "random-fleet": "random-fleet.toml"}


def fleet_template(name: str) -> str:
    """The text of a fleet template of ``dipolarnav scenario`` (a fleet file with a
    ``[fleet]`` generator, as ``examples/fleet_antipodal.toml`` and
    ``examples/fleet_random.toml``).

    Parameters
    ----------
    name : {"antipodal", "random-fleet"}

    Returns
    -------
    str
        The TOML document, its header comment saying how to run it.
    """
    from importlib.resources import files

    return files("dipolarnav").joinpath("data", FLEET_TEMPLATES[name]).read_text(encoding="utf-8")


def _scenario(args: argparse.Namespace) -> int:
    if args.name in FLEET_TEMPLATES:
        sys.stdout.write(fleet_template(args.name))
    else:
        sys.stdout.write(scenario_to_toml(scenarios.by_name(args.name)))
    return EXIT_OK


def _folder_name(name: str) -> str:
    """A scenario name made safe as one folder name (no separators, no leading dots)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).lstrip(".")
    return safe or "scenario"


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    if issubclass(category, FlatFieldWarning):
        print(f"dipolarnav: warning: {message}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``dipolarnav`` command; returns the exit code."""
    # The library's warnings (a flat field at the start) as one line each, like the errors.
    with warnings.catch_warnings():
        warnings.simplefilter("always", FlatFieldWarning)
        warnings.showwarning = _show_warning
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    commands = {"run": _run, "field": _field, "view": _view, "check": _check,
                "validate": _validate, "schema": _schema, "sweep": _sweep, "scenario": _scenario}
    try:
        return commands[args.command](args)
    except DipolarNavError as err:
        for line in str(err).splitlines():
            print(f"dipolarnav: error: {line}", file=sys.stderr)
        return getattr(err, "exit_code", EXIT_BAD_INPUT)  # a stopped sweep: 1 if runs were lost
    except KeyboardInterrupt as err:
        print("dipolarnav: interrupted", file=sys.stderr)
        result = getattr(err, "result", None)
        if result is not None:  # a sweep: what is kept, and how to continue
            print(f"dipolarnav: {result.runs_written} of {result.n_runs} runs are written in "
                  f"{result.directory / 'results'}; continue with:\n  {err.resume_command}",
                  file=sys.stderr)
            if result.summary and not getattr(args, "quiet", False):
                print(result.summary)
        return 130
    except BrokenPipeError:
        # The reader went away (`dipolarnav ... | head`): stop quietly, as Unix tools do.
        # Point stdout at devnull so that the interpreter's final flush does not fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
