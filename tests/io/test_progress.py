"""Progress: non-TTY lines every 10 %, TTY redraws with \\r and throttling, ETA from a
controlled clock, units on fields, quiet."""

import io

import pytest

from granucond_fmu.io.progress import CompileNote, Progress, format_duration, format_field


class Clock:
    def __init__(self):
        self.now = 1000.0  # arbitrary origin: only differences matter

    def __call__(self):
        return self.now


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_eta_numbers():
    c = Clock()
    p = Progress(2.0, stream=io.StringIO(), clock=c)
    c.now += 10.0
    p.update(0.5)
    # 0.5 s simulated in 10 s wall: 0.05 s/s, 1.5 s left -> 30 s (approx's default 1e-6: a few
    # roundings of the quotients here)
    assert p.last["elapsed"] == pytest.approx(10.0)
    assert p.last["eta"] == pytest.approx(30.0)
    assert p.last["fraction"] == pytest.approx(0.25)
    c.now += 50.0
    p.update(1.0)  # slower: 1.0 s in 60 s -> 1.0 s left at 1/60 -> 60 s
    assert p.last["eta"] == pytest.approx(60.0)
    # a restarted run measures its rate from where it started
    c2 = Clock()
    q = Progress(2.0, stream=io.StringIO(), clock=c2, t0=1.0)
    c2.now += 20.0
    q.update(1.5)  # 0.5 s in 20 s; 0.5 s left -> 20 s (not 0.5 * 20 / 1.5)
    assert q.last["eta"] == pytest.approx(20.0)
    # nothing done yet: unknown
    c3 = Clock()
    r = Progress(2.0, stream=io.StringIO(), clock=c3)
    r.update(0.0)
    assert r.last["eta"] is None and "ETA --:--" in r.line()


def test_eta_leaves_out_the_time_spent_compiling():
    """A cold first run compiles numba kernels for a minute or more while little simulated time
    passes: its rate, and the ETA, count only the run's own wall time (paused: CompileNote.seconds);
    before, the first run showed ETA 4:39:12 while numba compiled. Compilation before the run
    started is not the run's either."""
    c = Clock()
    compiled = [5.0]  # seconds compiled before the run starts: not subtracted from its elapsed
    p = Progress(2.0, stream=io.StringIO(), clock=c, paused=lambda: compiled[0])
    c.now += 50.0
    compiled[0] += 40.0  # 40 of these 50 s compiling
    p.update(0.5)
    # 0.5 s simulated in 10 s of running: 0.05 s/s, 1.5 s left -> 30 s (not 150 s)
    assert p.last["elapsed"] == pytest.approx(50.0)
    assert p.last["eta"] == pytest.approx(30.0)
    c.now += 10.0  # compiling still, and nothing simulated meanwhile: the rate stands
    compiled[0] += 10.0
    p.update(0.5)
    assert p.last["eta"] == pytest.approx(30.0)


def test_compile_note_seconds_counts_the_kernel_being_compiled():
    """CompileNote.seconds: the finished kernels' time plus the running compilation's."""
    from types import SimpleNamespace

    t = [0.0]
    note = CompileNote(stream=io.StringIO(), clock=lambda: t[0], quiet=True)
    event = SimpleNamespace(data={"dispatcher": SimpleNamespace(py_func=test_eta_numbers)})
    for start, end in ((0.0, 2.0), (5.0, 8.0)):  # two kernels, 2 s and 3 s
        t[0] = start
        note.on_start(event)
        t[0] = end
        note.on_end(event)
    assert note.seconds() == 5.0
    t[0] = 10.0
    note.on_start(event)  # a third one under way since t = 10 s
    t[0] = 14.0
    assert note.seconds() == 9.0


def test_non_tty_every_ten_percent():
    c, s = Clock(), io.StringIO()
    p = Progress(1.0, stream=s, clock=c)
    for i in range(101):  # 100 updates of 0.01 s, 1 s wall each
        c.now += 1.0
        p.update(i * 0.01, resistance=1.2e-5, solves=i)
    p.close(summary="101 solves")
    out = s.getvalue()
    assert "\r" not in out
    lines = out.splitlines()
    assert len(lines) == 11 + 1  # 0 %, 10 %, ..., 100 % and the summary
    assert lines[-1] == "101 solves"
    assert lines[3].startswith("t=0.3/1 s  30.0% ")
    # at 30 %: 31 s elapsed for 0.3 s -> 0.7 s left at 0.3/31 s/s = 72.33 s
    assert "elapsed 0:31 ETA 1:12" in lines[3]
    assert "resistance=1.2e-05 Ohm solves=30" in lines[3]
    assert lines[10].startswith("t=1/1 s 100.0% elapsed 1:41 ETA 0:00")


def test_non_tty_close_prints_the_last_state_once():
    c, s = Clock(), io.StringIO()
    p = Progress(10.0, stream=s, clock=c)
    p.update(0.0)
    c.now += 5
    p.update(2.5, **{"lid.current": 1e-3})   # crosses 10 % and 20 %: one line
    c.now += 5
    p.update(2.7)                             # same decile: held back ...
    p.close()                                 # ... until close
    p.close()                                 # idempotent
    lines = s.getvalue().splitlines()
    assert len(lines) == 3
    assert "lid.current=0.001 A" in lines[1]
    assert lines[2].startswith("t=2.7/10 s  27.0% elapsed 0:10 ETA 0:27")


def test_tty_redraws_in_place_and_throttles():
    c, s = Clock(), FakeTTY()
    p = Progress(1.0, stream=s, clock=c, min_interval=0.2, width=200)
    p.update(0.1, temperature_max=301.5)
    c.now += 0.1
    p.update(0.2, temperature_max=302.0)  # 0.1 s after the last draw: skipped
    c.now += 0.15
    p.update(0.3, temperature_max=303.0)  # 0.25 s after: drawn
    assert s.getvalue().count("\r") == 2
    frames = s.getvalue().split("\r")[1:]
    assert frames[0].startswith("[##..................] t=0.1/1 s  10.0%")
    assert "temperature_max=303 K" in frames[1]
    # 0.3 s in 0.25 s wall -> 0.7 s left at 1.2 s/s: ETA 0.583 s, rounds to 0:01
    assert "elapsed 0:00 ETA 0:01" in frames[1]
    assert "\n" not in s.getvalue()
    c.now += 0.01
    p.update(1.0)  # the end is always drawn, throttled or not
    assert s.getvalue().count("\r") == 3
    p.close(summary={"resistance": 2.5e-3, "solves": 7})
    out = s.getvalue()
    assert out.endswith("\nresistance=0.0025 Ohm solves=7\n")
    assert out.count("\n") == 2


def test_tty_blanks_leftovers_and_fits_width():
    c, s = Clock(), FakeTTY()
    p = Progress(1.0, stream=s, clock=c, min_interval=0.0, width=80)
    p.update(0.1, note="a rather long status text " * 5)
    first = s.getvalue().split("\r")[1]
    assert len(first) == 79  # cut: a wrapped line could not be redrawn with \r
    c.now += 2.0
    p.update(0.2)  # 0.2 s in 2 s: 0.8 s left at 0.1 s/s -> 8 s
    second = s.getvalue().split("\r")[2]
    assert len(second) == 79 and second.rstrip(" ").endswith("elapsed 0:02 ETA 0:08")


def test_quiet_and_formatting():
    s = FakeTTY()
    p = Progress(1.0, stream=s, quiet=True, clock=Clock())
    p.update(0.5, solves=1)
    p.close("done")
    assert s.getvalue() == ""
    assert p.last["fraction"] == 0.5  # still tracks the numbers
    assert format_duration(59.4) == "0:59"
    assert format_duration(3725) == "1:02:05"
    assert format_duration(float("inf")) == "--:--"
    assert format_field("electric_resistance", 1.234e-5) == "electric_resistance=1.23e-05 Ohm"
    assert format_field("joule_power", 2.0) == "joule_power=2 W"
    assert format_field("solves", 12) == "solves=12"
    with pytest.raises(ValueError):
        Progress(0.0)


def _fresh_kernel(k):
    """A numba kernel that no cache holds (built here, cache=False): its first call compiles,
    with a callee compiled inside it (a nested compilation)."""
    import numba as nb

    inner = nb.njit(lambda x: x * k)

    def outer(x):
        return inner(x) + 1.0

    outer.__qualname__ = f"outer_{k}"
    return nb.njit(outer)


def test_compile_note_says_at_once_what_numba_does():
    """An empty cache: the first compilation is announced at once (what, first run only, about
    how long, where cached), each top-level kernel gets a line, the total at the end; calls that
    compile nothing print nothing. Before CompileNote, a cold first run was minutes of nothing."""
    f = _fresh_kernel(2.0)
    s = io.StringIO()
    t = iter(range(0, 1000, 3))
    with CompileNote(stream=s, expected=60, clock=lambda: float(next(t))) as note:
        assert s.getvalue() == ""
        assert f(1.0) == 3.0
        first = s.getvalue()
        f(2.0)  # already compiled for float64: no event, no line
        assert s.getvalue() == first
    lines = s.getvalue().splitlines()
    assert lines[0].startswith("granucond: compiling the numba kernels (first run with an empty "
                               "cache only, about 60 s")
    assert "cached in " in lines[0]
    assert lines[1].startswith("  compiled ") and "outer_2.0 in 3.0 s" in lines[1]
    assert len(note.kernels) == 1  # the callee compiled inside it is part of its line
    assert lines[2] == "granucond: compiled 1 numba kernel in 0:03 (cached: the next run starts " \
                       "at once)"
    assert len(lines) == 3


def test_compile_note_quiet_says_one_line_and_nothing_when_cached():
    f = _fresh_kernel(3.0)
    s = io.StringIO()
    with CompileNote(stream=s, quiet=True):
        f(1.0)
    assert len(s.getvalue().splitlines()) == 1 and "compiling the numba kernels" in s.getvalue()
    s = io.StringIO()
    with CompileNote(stream=s):
        f(1.0)  # compiled: nothing to say
    assert s.getvalue() == ""
    note = CompileNote(stream=s).start()  # the CLI's form: start() and stop()
    note.stop()
    note.stop()  # idempotent
    assert s.getvalue() == ""


def test_granucond_run_listens_for_compilations(tmp_path, monkeypatch):
    """`granucond run` starts a CompileNote before it builds anything (so a cold cache is said at
    once) and stops it after the run, --quiet passed on."""
    from granucond_fmu import cli
    from granucond_fmu.gallery import write_seed_example
    from granucond_fmu.io import progress

    calls = []

    class Recorder(progress.CompileNote):
        def start(self):
            calls.append(("start", self.quiet))
            return super().start()

        def stop(self):
            calls.append(("stop", self.quiet))
            return super().stop()

    monkeypatch.setattr(progress, "CompileNote", Recorder)
    write_seed_example(tmp_path / "bed", "seed_voltage")
    code = cli.main(["run", str(tmp_path / "bed" / "scene.toml"), "--quiet", "--no-plot",
                     "--out", str(tmp_path / "out")])
    assert code == 0
    assert calls == [("start", True), ("stop", True)]


def test_a_refused_run_leaves_no_compile_listener(tmp_path, capsys):
    """A run whose scene is refused (exit 2) stops its CompileNote too: a later compilation in the
    same process prints nothing (the listener leaked before, and wrote into a later test's closed
    stderr)."""
    from granucond_fmu import cli

    assert cli.main(["run", str(tmp_path / "missing.toml"), "--quiet"]) == 2
    capsys.readouterr()
    _fresh_kernel(5.0)(1.0)  # compiles
    assert "compiling" not in capsys.readouterr().err
