"""What ``sitl run`` shows while a run goes on: sim time, height, speed and the learner's state.

The main job is ~11 minutes of sim time in which a person wants to see it learn. On a terminal:
one tqdm bar on sim time with the truth height, the real-time factor and the controller's last
status line (``fly smp`` prints one per learning phase: washout, learning, test). Elsewhere (CI,
a pipe, a log file) a bar redrawn with carriage returns is noise, so: one plain line every
``every_s`` of sim time and each status line of the controller as it comes.

The controller's status lines are read from its log file (``controller.log``, which the runner
writes anyway), from where the last read stopped: nothing is added to the lockstep loop.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import IO

#: controller output lines shown on the console (the learner's phase changes)
STATUS_PREFIXES = ("fly smp:",)


class RunConsole:
    """Progress of one run on ``stream`` (default stderr); a TTY gets a bar."""

    def __init__(
        self,
        name: str,
        duration_s: float,
        controller_log: Path,
        stream: IO[str] | None = None,
        every_s: float = 60.0,
    ) -> None:
        self.name = name
        self.duration_s = duration_s
        self.controller_log = controller_log
        self.stream = stream if stream is not None else sys.stderr
        self.every_s = every_s
        self._next_line_s = every_s
        self._log_pos = 0
        self._status = ""
        self._bar = None
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(
                total=round(duration_s, 3), unit="sim s", file=self.stream, desc=name,
                dynamic_ncols=True, mininterval=0.5,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} sim s "
                           "[{elapsed}{postfix}]",
            )  # fmt: skip

    def update(self, t_s: float, rtf: float, agl_m: float | None) -> None:
        """One progress report of the vehicle (once per sim second)."""
        status = self._read_status()
        height = "" if agl_m is None else f"height {agl_m:.2f} m, "
        if self._bar is not None:
            self._bar.n = min(t_s, self._bar.total)
            tail = f", {self._status}" if self._status else ""
            self._bar.set_postfix_str(f"{height}{rtf:.0f}x{tail}", refresh=False)
            self._bar.refresh()
            return
        for line in status:
            print(f"{self.name}: {line}", file=self.stream, flush=True)
        if t_s >= self._next_line_s:
            self._next_line_s += self.every_s
            print(
                f"{self.name}: {t_s:.0f}/{self.duration_s:.0f} sim s, {height}{rtf:.0f}x real time",
                file=self.stream,
                flush=True,
            )

    def _read_status(self) -> list[str]:
        """New status lines of the controller since the last call (the last one is kept)."""
        try:
            with open(self.controller_log, "rb") as f:
                f.seek(self._log_pos)
                chunk = f.read()
        except OSError:
            return []
        end = chunk.rfind(b"\n") + 1  # a line still being written waits for the next call
        self._log_pos += end
        lines = [ln.strip() for ln in chunk[:end].decode("utf-8", "replace").splitlines()]
        out = [ln for ln in lines if ln.startswith(STATUS_PREFIXES)]
        if out:
            self._status = out[-1].split(":", 1)[1].strip()
        return out

    def write(self, text: str, file: IO[str] | None = None) -> None:
        """A line of the runner's own (an event it fired) without breaking the bar."""
        if self._bar is not None:
            self._bar.write(text, file=file or self.stream)
        else:
            print(text, file=file or self.stream, flush=True)

    def finish(self) -> None:
        """The run reached its duration: a full bar (the last report may be a tick short)."""
        for line in self._read_status():
            if self._bar is None:
                print(f"{self.name}: {line}", file=self.stream, flush=True)
        if self._bar is not None:
            self._bar.n = self._bar.total
            self._bar.refresh()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
