"""Progress report for long runs: simulated time, percentage, wall time, ETA and live fields.

    prog = Progress(total_time=0.5)               # seconds of simulated time
    for ...:
        prog.update(t, resistance=R, solves=n)    # R [Ohm] is shown as "resistance=1.2e-05 Ohm"
    prog.close("42 solves")

On a terminal (stream.isatty()) one line is redrawn in place with "\\r", at most every
`min_interval` seconds of wall time so that printing never slows the run. Anywhere else
(CI logs, files, pipes) "\\r" would pile up into one unreadable line, so a plain line is
printed at the first update and then whenever another 10 % of the simulated time is done.

The ETA extrapolates the average rate so far, (t - t0) / elapsed simulated seconds per wall
second; it is unknown ("--:--") until some simulated time has passed.
"""

from __future__ import annotations

import math
import shutil
import sys
import time as _time

__all__ = ["Progress", "format_duration", "format_field"]

# Units of the fields a Simulation is expected to report, by name or by the last part of a
# dotted/underscored name ("lid.current", "electric_resistance"). SI only.
UNITS = {
    "resistance": "Ohm", "current": "A", "voltage": "V", "power": "W", "heat": "W",
    "temperature": "K", "force": "N", "pressure": "Pa", "dt": "s", "time": "s",
    "conductance": "S", "energy": "J",
}


def _unit(name, units):
    if name in units:
        return units[name]
    for sep in (".", "_"):
        for part in reversed(name.split(sep)):
            if part in units:
                return units[part]
    return ""


def format_duration(seconds) -> str:
    """Wall-clock duration as M:SS below an hour, H:MM:SS above; "--:--" when unknown."""
    if seconds is None or not math.isfinite(seconds):
        return "--:--"
    s = int(round(max(seconds, 0.0)))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def format_field(name, value, units=UNITS) -> str:
    """name=value[ unit]; floats with 3 significant digits, integers and strings as they are."""
    u = _unit(name, units)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        v = str(value)
    elif isinstance(value, int):
        v = str(value)
    else:
        v = f"{value:.3g}"
    return f"{name}={v} {u}" if u else f"{name}={v}"


class Progress:
    """Progress of a run over `total_time` seconds of simulated time.

    stream: where to write (stderr by default, so stdout stays clean for results).
    quiet: print nothing. min_interval: minimum wall time [s] between redraws on a TTY.
    clock: wall clock in seconds (time.monotonic; inject a fake one in tests).
    t0: simulated time [s] at which this run starts (a restarted run), for the rate.
    width: line width on a TTY (the terminal's width by default); longer lines are cut
    because a wrapped line can no longer be redrawn with "\\r".
    units: extra/overriding {field name: unit} entries.
    """

    BAR = 20  # characters of the bar on a TTY

    def __init__(self, total_time, stream=None, quiet=False, min_interval=0.2, *,
                 clock=_time.monotonic, t0=0.0, width=None, units=None):
        total_time = float(total_time)
        if not total_time > 0.0 or not math.isfinite(total_time):
            raise ValueError(f"total_time must be a positive number of seconds, got {total_time}")
        self.total = total_time
        self.t0 = float(t0)
        self.stream = sys.stderr if stream is None else stream
        self.quiet = bool(quiet)
        self.min_interval = float(min_interval)
        self.clock = clock
        self.units = {**UNITS, **(units or {})}
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.width = width
        self.start = clock()
        self.last = None          # the numbers of the latest update, see _state
        self._fields = {}
        self._last_draw = None    # wall time of the last TTY redraw
        self._drawn_len = 0       # length of the line on screen, to blank leftovers
        self._decile = -1         # last 10 % step printed on a non-TTY
        self._printed_last = False
        self.closed = False

    # -- numbers ------------------------------------------------------------------------
    def _state(self, t, now):
        elapsed = now - self.start
        frac = min(max(t / self.total, 0.0), 1.0)
        done = t - self.t0
        eta = None
        if done > 0.0 and elapsed > 0.0:
            rate = done / elapsed  # simulated seconds per wall second
            eta = max(self.total - t, 0.0) / rate
        return {"t": t, "fraction": frac, "elapsed": elapsed, "eta": eta}

    def line(self, bar=False) -> str:
        """The status line of the latest update."""
        s = self.last
        pct = 100.0 * s["fraction"]
        head = f"t={s['t']:.4g}/{self.total:.4g} s {pct:5.1f}%"
        if bar:
            n = int(self.BAR * s["fraction"])
            head = "[" + "#" * n + "." * (self.BAR - n) + "] " + head
        out = f"{head} elapsed {format_duration(s['elapsed'])} ETA {format_duration(s['eta'])}"
        if self._fields:
            out += "  " + " ".join(format_field(k, v, self.units)
                                   for k, v in self._fields.items())
        return out

    # -- output -------------------------------------------------------------------------
    def update(self, t, **fields):
        """Report simulated time t [s] and the fields to show (name=value)."""
        if self.closed:
            return
        now = self.clock()
        self.last = self._state(float(t), now)
        self._fields = fields
        if self.quiet:
            return
        if self.tty:
            finished = self.last["fraction"] >= 1.0
            if (self._last_draw is None or finished
                    or now - self._last_draw >= self.min_interval):
                self._draw(now)
        else:
            decile = int(math.floor(10.0 * self.last["fraction"] + 1e-9))
            if decile > self._decile:
                self._decile = decile
                self.stream.write(self.line() + "\n")
                self.stream.flush()
                self._printed_last = True
            else:
                self._printed_last = False

    def _draw(self, now):
        width = self.width or shutil.get_terminal_size((100, 24)).columns
        text = self.line(bar=True)[: max(width - 1, 10)]
        pad = " " * max(self._drawn_len - len(text), 0)  # blank what a longer line left
        self.stream.write("\r" + text + pad)
        self.stream.flush()
        self._drawn_len = len(text)
        self._last_draw = now

    def close(self, summary=None):
        """Finish: draw the final state (if not already shown) and end the line; then print
        `summary` (a string, or {name: value} shown like the fields) on its own line."""
        if self.closed:
            return
        self.closed = True
        if self.quiet:
            return
        if self.last is not None:
            if self.tty:
                self._draw(self.clock())
                self.stream.write("\n")
            elif not self._printed_last:
                self.stream.write(self.line() + "\n")
        if summary is not None:
            if isinstance(summary, dict):
                summary = " ".join(format_field(k, v, self.units) for k, v in summary.items())
            self.stream.write(f"{summary}\n")
        self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
