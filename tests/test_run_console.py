"""What sitl run shows while it runs (issue 22, item 6): plain lines on sim time with the height
and the learner's phase lines when not on a terminal, one bar with the same on a terminal."""

from __future__ import annotations

import io

from harness.runner.console import RunConsole


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_every_minute_of_sim_time_and_each_learner_line(tmp_path):
    log = tmp_path / "controller.log"
    log.write_text("fly: connecting ...\nfly smp: [t=5.0 s] washout: |W_out| = 0.0000\n")
    out = io.StringIO()
    con = RunConsole("hover", 180.0, log, stream=out, every_s=60.0)
    for t in range(1, 181):
        if t == 100:
            with log.open("a") as f:
                f.write(
                    "fly smp: [t=99.0 s] learning (EH): |W_out| = 0.0100\nfly smp: [t=99.5 s] te"
                )
        con.update(float(t), 25.0, 2.0)
    con.finish()
    lines = out.getvalue().splitlines()
    assert lines[0] == "hover: fly smp: [t=5.0 s] washout: |W_out| = 0.0000"
    assert "hover: 60/180 sim s, height 2.00 m, 25x real time" in lines
    assert sum("sim s, height" in ln for ln in lines) == 3  # 60, 120, 180: no flood
    assert "hover: fly smp: [t=99.0 s] learning (EH): |W_out| = 0.0100" in lines
    assert not any(ln[-2:] == "te" for ln in lines)  # a line still being written waits
    assert "\r" not in out.getvalue()


def test_a_terminal_gets_one_bar_with_height_and_the_learner_state(tmp_path):
    log = tmp_path / "controller.log"
    log.write_text("fly smp: [t=13.3 s] learning (EH): |W_out| = 0.0000\n")
    out = Tty()
    con = RunConsole("hover", 680.0, log, stream=out)
    con.update(260.0, 23.0, 2.48)
    con.finish()
    con.close()
    text = out.getvalue()
    assert "height 2.48 m, 23x, [t=13.3 s] learning (EH)" in text
    assert "680/680 sim s" in text
