"""The README's examples do what the README says (issue 22): each is a file under examples/,
run here against a real `sitl vehicle`, and the README shows that file's code."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from mavpeer import start_vehicle_default_links

ROOT = Path(__file__).resolve().parents[1]
pytest.importorskip("mavsdk.asyncio")


def test_readme_shows_the_example_files():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    code = (ROOT / "examples/mavsdk_hover.py").read_text().split('"""', 2)[2].lstrip("\n")
    assert code in blocks, "README's MAVSDK block is not examples/mavsdk_hover.py"


def test_mavsdk_hover_example_holds_2m_and_lands():
    vehicle = start_vehicle_default_links()
    try:
        r = subprocess.run(
            [sys.executable, "examples/mavsdk_hover.py"], cwd=ROOT, capture_output=True,
            text=True, timeout=120,
        )  # fmt: skip
    finally:
        vehicle.terminate()
        vehicle.wait(10)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    m = re.search(r"height ([\d.]+) m after .* \(highest ([\d.]+) m\)", r.stdout)
    assert m, r.stdout
    assert abs(float(m.group(1)) - 2.0) < 0.2 and float(m.group(2)) < 2.5
    assert "landed and disarmed" in r.stdout
