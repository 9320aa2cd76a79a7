"""Numbers the prose quotes from the paper's run are that run's numbers.

``docs/paper/summary.json`` is the run's own summary (``tests/test_project.py`` checks it
against a fresh run); the pages that quote it in words are checked against it here, so that a
change of the run that changes a quoted number fails until the prose says it too.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from dipolarnav.engines._simulate import COMPILE_NOTICE

ROOT = Path(__file__).resolve().parents[1]
SUMMARY = json.loads((ROOT / "docs" / "paper" / "summary.json").read_text())
README = (ROOT / "README.md").read_text()
INDEX = (ROOT / "docs" / "index.md").read_text()
PAPER = (ROOT / "docs" / "paper.md").read_text()


def _steps() -> str:
    return f"{SUMMARY['steps']:,}".replace(",", " ")


@pytest.mark.parametrize("page", [README, INDEX], ids=["README", "index"])
def test_arrival_time_and_heading_in_words(page):
    assert f"t = {SUMMARY['time_to_goal']:.2f} s" in page
    heading = round(math.degrees(SUMMARY["final_heading_error"]))
    assert re.search(rf"heading\s+{heading} degrees off", page), heading


def test_the_bank_at_arrival_in_words():
    bank = -SUMMARY["final_bank_error"]  # goal bank 0 minus the final bank
    assert f"bank at {bank:.2f} rad" in INDEX
    assert f"the run ends at {bank:.3f}" in PAPER


def test_the_paper_table_is_the_run():
    s = SUMMARY
    assert f"**reached** at t = {s['time_to_goal']:.2f} s ({_steps()} steps)" in PAPER
    assert (f"bank {s['final_bank_error']:+.3f}, elevation {s['final_elevation_error']:+.3f}, "
            f"azimuth {s['final_azimuth_error']:+.3f}; heading {s['final_heading_error']:.3f} "
            f"({round(math.degrees(s['final_heading_error']))} deg)") in PAPER
    assert f"{s['min_clearance']:.2f}, to {s['min_clearance_to']}" in PAPER
    assert f"| path length | {s['path_length']:.1f} |" in PAPER


def test_compile_times_quoted_are_the_notice_s():
    seconds = re.search(r"about (\d+) s", COMPILE_NOTICE).group(1)
    for page in (PAPER, (ROOT / "docs" / "getting-started.md").read_text()):
        quoted = re.findall(r"compiles the kernel once, about (\d+) s", page)
        assert all(q == seconds for q in quoted), quoted
    assert "compiles the kernel once, about" in PAPER
