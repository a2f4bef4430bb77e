"""Every ``sitl`` / ``fly`` command line in the README's and the user guide's shell blocks is one
the programs accept (issue 22): the options exist and their values parse, so the docs cannot drift
from the CLI. Each line goes through the real parser (``build_parser().parse_args``), nothing
runs."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from controllers.cli import build_parser as fly_parser
from harness.cli import build_parser as sitl_parser

ROOT = Path(__file__).resolve().parents[1]


def readme_command_lines(doc: str = "README.md") -> list[str]:
    text = (ROOT / doc).read_text()
    out = []
    for lang, block in re.findall(r"```(\w*)\n(.*?)```", text, flags=re.S):
        if lang == "python":
            continue
        for raw in block.splitlines():
            for part in raw.split("#")[0].split("&&"):
                # "[--opt value]" is usage notation for an optional part: check it too
                line = re.sub(r"\[([^\]]*)\]", r"\1", part).strip().rstrip("&").strip()
                if line.startswith(("sitl ", "fly ")):
                    out.append(line)
    return out


LINES = readme_command_lines()
GUIDE_LINES = readme_command_lines("docs/user-guide.md")


def test_the_readme_has_command_lines():
    assert len(LINES) >= 15  # the vehicle, flavours, scenarios, sweeps, fly on each autopilot


@pytest.mark.parametrize("line", LINES + GUIDE_LINES)
def test_readme_command_line_parses(line):
    prog, *args = shlex.split(line)
    parser = sitl_parser() if prog == "sitl" else fly_parser()
    try:
        parser.parse_args(args)
    except SystemExit as exc:  # argparse's usage error (exit 2)
        pytest.fail(f"README line does not parse ({exc.code}): {line}")


def test_every_image_the_readme_shows_is_in_the_repository_and_is_a_png():
    """The README's overview picture (issue 22) and any other image it embeds: the file exists
    and is a real PNG of a plausible size, so the page never shows a broken image."""
    images = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", (ROOT / "README.md").read_text())
    assert any(name.endswith("overview_hover_bootstrap.png") for name in images), images
    for name in images:
        data = (ROOT / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
