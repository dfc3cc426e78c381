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

    with CompileNote():                           # numba compiling (a cold cache) is said at once
        ...run...

numba compiles a kernel on its first call and keeps the machine code in its on-disk cache; on a
fresh machine (an empty cache) the first run spends most of its first minutes compiling, and
`CompileNote` says so on stderr the moment numba starts: what is happening, about how long it
takes, where the result is cached, then one line per kernel compiled (redrawn in place on a
terminal). With the cache filled nothing is printed.
"""

from __future__ import annotations

import math
import shutil
import sys
import time as _time

__all__ = ["Progress", "CompileNote", "format_duration", "format_field"]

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
    paused: a callable giving the wall seconds so far that are not the run's (numba compiling,
    CompileNote.seconds): left out of the rate, so that the ETA is that of the run itself.
    """

    BAR = 20  # characters of the bar on a TTY

    def __init__(self, total_time, stream=None, quiet=False, min_interval=0.2, *,
                 clock=_time.monotonic, t0=0.0, width=None, units=None, paused=None):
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
        self.paused = paused
        self._paused0 = paused() if paused is not None else 0.0  # paused before this run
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
        working = elapsed - ((self.paused() - self._paused0) if self.paused is not None else 0.0)
        eta = None
        if done > 0.0 and working > 0.0:
            rate = done / working  # simulated seconds per wall second of the run itself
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


# The default scene's kernels compiled in 35 s of wall time on this 2-core machine under load 7
# (cold cache, README "Fresh machine"); the note says "about" it: a loaded machine takes longer.
COLD_COMPILE_SECONDS = 40


class CompileNote:
    """Context manager that reports numba compilations (cache misses) on `stream` (stderr).

    At the first compilation: one line saying that the kernels are being compiled, that this
    happens on the first run only (the machine code is cached), about how long it takes
    (`expected` seconds) and the cache folder. Then, unless quiet, one line per top-level kernel
    with its compile time and the total so far (on a terminal one line redrawn in place). On exit,
    if anything was compiled and not quiet: the total. quiet: only the first line (it goes to
    stderr, and a silent pause of minutes is worse than one line). Nothing is printed when every
    kernel loads from the cache.

    Listens to numba's "numba:compile" events (numba.core.event), which fire only when a
    kernel is compiled, never when it is loaded from the cache."""

    def __init__(self, stream=None, quiet=False, expected=COLD_COMPILE_SECONDS, *,
                 clock=_time.monotonic):
        self.stream = sys.stderr if stream is None else stream
        self.quiet = bool(quiet)
        self.expected = expected
        self.clock = clock
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.kernels = []         # (name, seconds) of the top-level kernels compiled
        self.started = None       # wall time of the first compilation
        self._depth = 0
        self._t0 = None
        self._name = None
        self._listener = None

    # numba calls these (numba.core.event.Listener); nested events are the callees of a kernel
    def on_start(self, event):
        self._depth += 1
        if self._depth > 1:
            return
        disp = event.data["dispatcher"]
        f = disp.py_func
        self._name = f"{f.__module__.removeprefix('granucond_fmu.')}.{f.__qualname__}"
        self._t0 = self.clock()
        if self.started is None:
            self.started = self._t0
            self._header(disp)
        elif self.tty and not self.quiet:
            self._write(f"\r\x1b[K  compiling {self._name} ... "
                        f"({len(self.kernels)} done, {format_duration(self._t0 - self.started)})")

    def on_end(self, event):
        self._depth -= 1
        if self._depth > 0 or self._t0 is None:  # None: started listening mid-compilation
            self._depth = max(self._depth, 0)
            return
        now = self.clock()
        self.kernels.append((self._name, now - self._t0))
        if self.quiet:
            return
        line = (f"  compiled {self._name} in {now - self._t0:.1f} s "
                f"({len(self.kernels)} kernels, {format_duration(now - self.started)} so far)")
        self._write(f"\r\x1b[K{line}" if self.tty else line + "\n")

    def _header(self, disp):
        import numba

        where = numba.config.CACHE_DIR or None
        if not where:
            path = getattr(getattr(disp, "stats", None), "cache_path", None)
            where = str(path) if path else "numba's cache folder"  # None: an uncached kernel
            where = where.split("/granucond_fmu/")[0] + "/granucond_fmu/*/__pycache__" \
                if "/granucond_fmu/" in where else where
        pre = "\r\x1b[K" if self.tty else ""
        self._write(f"{pre}granucond: compiling the numba kernels (first run with an empty cache "
                    f"only, about {self.expected:.0f} s on 2 cores, longer on a loaded machine; "
                    f"cached in {where})\n")

    def _write(self, text):
        self.stream.write(text)
        self.stream.flush()

    def seconds(self) -> float:
        """Wall seconds spent compiling so far, the kernel being compiled now included."""
        total = sum(sec for _, sec in self.kernels)
        if self._depth > 0 and self._t0 is not None:
            total += self.clock() - self._t0
        return total

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False

    def start(self):
        """Listen to numba's compilations from now on (as entering the context); returns self."""
        from numba.core import event

        note = self

        class _Listener(event.Listener):
            def on_start(self, ev):
                note.on_start(ev)

            def on_end(self, ev):
                note.on_end(ev)

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def stop(self):
        """Stop listening (as leaving the context) and, if kernels were compiled and not quiet,
        say how many and how long they took in all."""
        from numba.core import event

        if self._listener is None:
            return
        event.unregister("numba:compile", self._listener)
        self._listener = None
        if self.kernels and not self.quiet:
            total = sum(sec for _, sec in self.kernels)
            self._write(("\r\x1b[K" if self.tty else "") +
                        f"granucond: compiled {len(self.kernels)} numba kernel"
                        f"{'s' if len(self.kernels) != 1 else ''} in "
                        f"{format_duration(total)} (cached: the next run starts at once)\n")
