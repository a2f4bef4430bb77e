"""overview.png's title: the verdict and every criterion's, wrapped between criteria."""

from __future__ import annotations

from harness.runner.overview import criteria_title


def test_title_names_the_verdict_and_each_criterion_and_wraps_between_them():
    criteria = [
        {"verdict": "pass", "expr": "not crashed"},
        {"verdict": "fail", "expr": "rmse_alt_m < 0.15 over [560, 680]"},
        {"verdict": "pass", "expr": "takeoff_time_s < 300"},
    ]
    title = criteria_title("hover_bootstrap", "FAILED", criteria, width=50)
    lines = title.split("\n")
    assert lines[0] == "hover_bootstrap: FAILED"
    assert "FAIL rmse_alt_m < 0.15 over [560, 680]" in title
    assert title.count("PASS ") == 2
    # no criterion is cut in two by the wrapping
    for c in criteria:
        assert any(c["expr"] in line for line in lines[1:])
    assert all(len(line) <= 50 for line in lines[1:])
