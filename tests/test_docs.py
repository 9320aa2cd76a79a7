"""The manual: the site builds with warnings as errors, every code block of it runs, and what it
says about the command line and the library is what they do.

Code blocks (``docs/*.md`` and ``README.md``) run in a fresh temporary folder per page, which
holds links to the repository's ``examples/`` and ``benchmarks/`` and an empty ``docs/``, in
page order: a ``bash`` block as one ``bash -e`` script, each ``$ `` line of a ``console`` block
on its own with the exit code its ``# exit code N`` comment states (else 0), the ``python``
blocks of a page in one namespace. Other blocks (``toml``, plain text) are shown, not run. An
HTML comment right before a block changes what runs::

    <!-- docs-test: skip (why) -->                the block is not run (the reason is required)
    <!-- docs-test: replace "OLD" "NEW" ... -->    text replaced before it runs
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

import dipolarnav as dn
from dipolarnav import cli
from dipolarnav.results._run_folder import TRAJECTORY_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]
RUN_LANGUAGES = ("bash", "console", "python")

_BLOCK = re.compile(r"(?:<!--\s*docs-test:(?P<directive>.*?)-->\s*\n)?"
                    r"^(?P<indent>[ \t]*)```(?P<lang>[\w-]*)[^\n]*\n(?P<body>.*?)^(?P=indent)```",
                    re.S | re.M)


@dataclass
class Block:
    page: Path
    line: int
    lang: str
    body: str
    skip: str | None = None


def code_blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    blocks = []
    for m in _BLOCK.finditer(text):
        indent = m.group("indent")
        body = "".join(line[len(indent):] + "\n" for line in m.group("body").splitlines())
        block = Block(page, text.count("\n", 0, m.start("lang")) + 1, m.group("lang"), body)
        directive = (m.group("directive") or "").strip()
        if directive.startswith("skip"):
            block.skip = directive[len("skip"):].strip().strip("()")
        elif directive.startswith("replace"):
            words = shlex.split(directive[len("replace"):])
            assert words and len(words) % 2 == 0, f"{page.name}:{block.line}: replace needs pairs"
            for old, new in zip(words[::2], words[1::2], strict=True):
                assert old in block.body, f"{page.name}:{block.line}: {old!r} not in the block"
                block.body = block.body.replace(old, new)
        elif directive:
            raise AssertionError(f"{page.name}:{block.line}: unknown docs-test directive {directive!r}")
        blocks.append(block)
    return blocks


def _environment() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg", NO_MKDOCS_2_WARNING="1")
    # The interpreter running the tests (its `dipolarnav` script, its `python`) comes first.
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def _workspace(tmp_path: Path) -> Path:
    for name in ("examples", "benchmarks"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    (tmp_path / "docs").mkdir()
    return tmp_path


def _console_commands(block: Block) -> list[tuple[str, int]]:
    commands = []
    for line in block.body.splitlines():
        if line.startswith("$ "):
            command, _, comment = line[2:].partition("#")
            code = re.search(r"exit code (\d+)", comment)
            commands.append((command.strip(), int(code.group(1)) if code else 0))
    return commands


def _run_shell(script: str, cwd: Path, where: str, expected: int = 0) -> None:
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=cwd, env=_environment(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == expected, (f"{where}: exit code {proc.returncode}, expected {expected}\n"
                                         f"{script}\n{proc.stderr[-3000:]}")
    assert "Traceback" not in proc.stderr, f"{where}:\n{proc.stderr[-3000:]}"


def test_every_skipped_block_says_why():
    for page in PAGES:
        for block in code_blocks(page):
            assert block.skip is None or block.skip, f"{page.name}:{block.line}: a skip needs a reason"


PAGES_WITH_CODE = [p for p in PAGES if any(b.lang in RUN_LANGUAGES and b.skip is None
                                           for b in code_blocks(p))]


@pytest.mark.parametrize("page", PAGES_WITH_CODE, ids=lambda p: p.name)
def test_every_code_block_of_the_page_runs(page, tmp_path, monkeypatch):
    runnable = [b for b in code_blocks(page) if b.lang in RUN_LANGUAGES and b.skip is None]
    cwd = _workspace(tmp_path)
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict = {"__name__": "__docs__"}
    for block in runnable:
        where = f"{page.name}:{block.line}"
        if block.lang == "bash":
            _run_shell(block.body, cwd, where)
        elif block.lang == "console":
            commands = _console_commands(block)
            assert commands, f"{where}: a console block without '$ ' lines"
            for command, expected in commands:
                _run_shell(command, cwd, f"{where}: {command}", expected)
        else:
            with contextlib.redirect_stdout(io.StringIO()):
                exec(compile(block.body, where, "exec"), namespace)  # noqa: S102


def test_code_block_directives_are_understood(tmp_path):
    page = tmp_path / "page.md"
    page.write_text('text\n\n<!-- docs-test: skip (needs a network) -->\n```bash\npip install x\n```\n\n'
                    '<!-- docs-test: replace "1000" "10" -->\n```python\nn = 1000\n```\n\n'
                    '    ```toml\n    a = 1\n    ```\n')
    skipped, replaced, indented = code_blocks(page)
    assert (skipped.lang, skipped.skip) == ("bash", "needs a network")
    assert (replaced.skip, replaced.body) == (None, "n = 10\n")
    assert (indented.lang, indented.body) == ("toml", "a = 1\n")
    page.write_text('<!-- docs-test: replace "absent" "x" -->\n```bash\necho\n```\n')
    with pytest.raises(AssertionError, match="not in the block"):
        code_blocks(page)


# -- the site ------------------------------------------------------------------------------
_DOCS_PACKAGES = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    missing = [name for name in _DOCS_PACKAGES if importlib.util.find_spec(name.split(".")[0]) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed: pip install -e '.[docs]'")
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=ROOT, env=_environment(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "WARNING" not in proc.stderr, proc.stderr[-4000:]
    for page in DOCS.glob("*.md"):
        built = site / ("index.html" if page.stem == "index" else f"{page.stem}/index.html")
        assert built.is_file(), page.name
    api = (site / "api" / "index.html").read_text(encoding="utf-8")
    for name in dn.__all__:
        if name in dn._ALIASES:  # an old name, said in the text (docs/api.md, "Fleets")
            assert name in api, name
        elif name[0].isupper() or callable(getattr(dn, name)):
            assert f'id="dipolarnav.{name}"' in api, name
    assert 'id="dipolarnav.plotting.field_figure"' in api and 'id="dipolarnav.viewer.write_html"' in api
    assert ":class:<code>" not in api and "<p>.. math::" not in api  # tidied by docs/_hooks
    # Nothing the pages load comes from the network (no web fonts, no CDN scripts).
    for html in site.rglob("*.html"):
        text = html.read_text(encoding="utf-8")
        assert "fonts.googleapis" not in text and "fonts.gstatic" not in text, html
        assert not re.search(r'<(?:script|link)[^>]+(?:src|href)="https?://', text), html


def test_every_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text().split("\nnav:", 1)[1]
    for page in DOCS.glob("*.md"):
        assert f" {page.name}" in nav, page.name


# -- what the manual and the help say --------------------------------------------------------
def _help(*argv: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as stop:
        cli.main([*argv, "--help"])
    assert stop.value.code == 0
    return " ".join(out.getvalue().split())


def test_run_help_names_the_columns_trajectory_csv_has():
    text = _help("run").replace(",", " ")
    for column in TRAJECTORY_COLUMNS:
        assert f" {column} " in text, column


@pytest.mark.parametrize("command", ["check", "field", "validate"])
def test_set_help_names_no_option_the_command_lacks(command):
    text = _help(command)
    assert "--set" in text and "--duration" not in text and "--time-step" not in text


def test_set_help_of_run_names_the_options_that_win():
    assert "--duration, --time-step and --field still win" in _help("run")


def test_top_level_help_gives_every_commands_exit_codes():
    text = _help()
    for words in ("run 0 reached", "check 0 the goal is the only minimum", "sweep 0 the sweep completed",
                  "130 interrupted", "2 bad input"):
        assert words in text, words


def test_critical_points_takes_a_scenario_as_field_figure_does():
    scenario = dn.load_scenario(ROOT / "examples" / "spurious_minimum.toml")
    from_scenario = dn.critical_points(scenario, starts=50, seed=3)
    from_field = dn.critical_points(scenario.field(), starts=50, seed=3)
    assert [p.kind for p in from_scenario.points] == [p.kind for p in from_field.points]
    assert all((a.position == b.position).all() for a, b in zip(from_scenario.points, from_field.points,
                                                                strict=True))
    with pytest.raises(TypeError, match="DipolarField or a Scenario"):
        dn.critical_points("paper")


def test_plotting_and_viewer_are_imported_on_first_use():
    code = ("import sys, dipolarnav as dn\n"
            "assert 'matplotlib' not in sys.modules and 'plotly' not in sys.modules\n"
            "assert callable(dn.plotting.field_figure) and callable(dn.viewer.write_html)\n"
            "from dipolarnav import plotting, viewer\n"
            "assert 'plotting' in dir(dn)\n"
            "try:\n    dn.no_such_thing\nexcept AttributeError as err:\n    print(err)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_environment())
    assert proc.returncode == 0, proc.stderr
    assert "has no attribute 'no_such_thing'" in proc.stdout


def test_the_repository_cites_nothing_outside_itself():
    files = [ROOT / "README.md", ROOT / "mkdocs.yml", ROOT / "pyproject.toml", ROOT / ".ci" / "run",
             *DOCS.rglob("*.md"), *(ROOT / "src").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py"),
             *(ROOT / "examples").glob("*.toml")]
    for path in files:
        text = path.read_text(encoding="utf-8")
        assert "../shared" not in text and not re.search(r"\bSPEC\b", text), path


def test_gitignore_covers_what_the_documented_commands_write():
    ignored = (ROOT / ".gitignore").read_text().split()
    # results/ at the top only: src/dipolarnav/results/ is the package's results layer
    for folder in ("/results/", "sweep-out/", "dipolarnav-out/", "site/"):
        assert folder in ignored, folder
