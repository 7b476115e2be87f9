"""The run log (issue 24): ``RUN/run.log`` with the start summary, guard trips and the end summary;
``--no-progress`` prints periodic progress lines; the ETA leaves the compiling first step out.  No wall-clock
time is asserted: the ETA is tested on synthetic timestamps."""

import io
from types import SimpleNamespace

import numpy as np
import pytest

from hemosph.app import cli
from hemosph.app.runlog import (
    LOG_EVERY_S,
    RUN_LOG,
    Progress,
    eta_seconds,
    format_duration,
    next_fraction_time,
    particles_by_kind,
)

CAVITY = ["run", "cavity", "--set", "fluid.nu=0.01", "--set", "numerics.dx=0.1", "--threads", "1"]


def test_no_progress_prints_log_lines_and_writes_run_log(tmp_path, capsys):
    out = tmp_path / "cav"
    assert cli.main([*CAVITY, "--t-end", "0.05", "--no-progress", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("hemosph: cavity: step ")]
    assert len(lines) >= 5  # every 5 % of t_end at least
    assert "particle-steps/s" in lines[-1] and "ETA" in lines[-1] and "(100.0%)" in lines[-1]
    assert "first step done" in err and "(compiling)" in err
    text = (out / RUN_LOG).read_text(encoding="utf-8")
    # the start summary
    assert "run of scene 'cavity' started" in text
    assert "particles: 324 (fluid 100, wall 44, ghost 180)" in text
    assert "dx = 0.1 m, h = 0.125 m, c = 20 m/s, first dt = " in text
    assert "steps estimate: about" in text and "threads: 1" in text and "memory estimate: particle arrays" in text
    # the progress lines and the end summary
    assert "cavity: step " in text and "ETA" in text
    assert "run ended" in text and "status finished" in text and "after compilation" in text
    assert "time per part: neighbors" in text
    assert text.index("started") < text.index("first step done") < text.index("run ended")


def test_a_guard_trip_is_in_the_run_log(tmp_path, capsys):
    out = tmp_path / "trip"
    rc = cli.main([*CAVITY, "--set", "guards.max_density_variation=1e-9", "--t-end", "0.05", "--no-progress",
                   "--out", str(out)])
    assert rc == 3
    text = (out / RUN_LOG).read_text(encoding="utf-8")
    assert "GUARD TRIP: run stopped by guard 'density'" in text
    assert "status failed" in text and text.index("GUARD TRIP") < text.index("run ended")
    assert "started" in text


def test_eta_excludes_compilation():
    # 100 s of compiling in the first step (which advanced 0.01 s), then 1 s of simulated time per 10 s wall
    mark = (100.0, 0.01)
    assert eta_seconds(0.01, 10.0, 100.0, mark) is None  # no time since the mark: no rate yet
    assert eta_seconds(1.01, 10.0, 110.0, mark) == pytest.approx(89.9)  # 8.99 s left at 10 s wall per s
    assert eta_seconds(5.01, 10.0, 150.0, mark) == pytest.approx(49.9)
    assert eta_seconds(10.0, 10.0, 200.0, mark) == 0.0
    assert eta_seconds(3.0, 10.0, 50.0, None) is None  # still compiling
    # a rate over the whole wall time (compilation included) would say 8.99 * 110 / 1.01 = 979 s
    assert eta_seconds(1.01, 10.0, 110.0, (0.0, 0.0)) > 900


def test_format_duration_and_fraction_marks():
    assert format_duration(None) == "?" and format_duration(float("inf")) == "?"
    assert format_duration(5) == "0:05" and format_duration(125.4) == "2:05" and format_duration(3725) == "1:02:05"
    assert next_fraction_time(0.0, 2.0) == pytest.approx(0.1)
    assert next_fraction_time(0.1, 2.0) == pytest.approx(0.2)  # on a mark: the next one
    assert next_fraction_time(0.15, 2.0) == pytest.approx(0.2)
    assert particles_by_kind(np.array([0, 0, 1, 2, 0], np.int8)) == "5 (fluid 3, wall 1, ghost 1)"


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _sim(step, t, n=100):
    return SimpleNamespace(step_count=step, t=t, P=SimpleNamespace(n=n), max_density_variation=0.001)


def test_progress_says_compiling_until_the_first_step_ends_and_then_an_eta():
    clock, stream = _Clock(), io.StringIO()
    prog = Progress("log", 10.0, "box", stream=stream, clock=clock)
    assert prog.status(_sim(0, 0.0), clock()) == "compiling"
    assert prog.line(_sim(0, 0.0), clock()).endswith(", compiling")
    clock.now = 60.0  # the first step compiled for a minute
    prog.on_step(_sim(1, 0.001))
    assert prog.compile_s == 60.0 and "first step done in 60.0 s (compiling)" in stream.getvalue()
    for k in range(2, 1002):  # then 1000 steps of 0.001 s sim at 0.01 s wall each
        clock.now += 0.01
        prog.on_step(_sim(k, 0.001 * k))
    wall = clock.now
    assert prog.eta(1.001, wall) == pytest.approx(8.999 * 10.0, rel=1e-6)  # 10 s wall per s sim, not 70
    assert "ETA 1:30" in prog.status(_sim(1001, 1.001), wall)
    assert prog.rate() == pytest.approx(100 / 0.01)  # particle-steps per wall second after compilation
    lines = [ln for ln in stream.getvalue().splitlines() if "step" in ln and "ETA" in ln]
    assert len(lines) >= 2  # at 5 % (0.5 s sim) and every LOG_EVERY_S of wall time
    assert any("(10.0%)" in ln for ln in lines) and LOG_EVERY_S > 0


def test_progress_none_prints_nothing():
    clock, stream = _Clock(), io.StringIO()
    prog = Progress("none", 1.0, "box", stream=stream, clock=clock)
    for k in range(1, 50):
        clock.now += 1.0
        prog.on_step(_sim(k, 0.02 * k))
    assert stream.getvalue() == ""
    with pytest.raises(ValueError, match="progress mode"):
        Progress("loud", 1.0, "box")


def test_a_run_that_commits_nothing_for_a_long_time_says_so():
    """Issue 26: a run that commits nothing for a long wall time says so in its log (every QUIET_S), and
    stops saying so once something is committed."""
    from hemosph.app.runlog import QUIET_S

    clock, stream = _Clock(), io.StringIO()
    committed = {"step": 0}
    prog = Progress("log", 1e6, "box", stream=stream, clock=clock, committed=lambda: committed["step"])
    quiet = []
    for k in range(1, 40):
        clock.now += 20.0
        prog.on_step(_sim(k, 1e-3 * k))
        quiet = [ln for ln in stream.getvalue().splitlines() if "nothing committed" in ln]
    assert len(quiet) == int(38 * 20.0 // QUIET_S) and "last committed step 0" in quiet[0]
    committed["step"] = 39
    n = len(quiet)
    for k in range(40, 40 + int(QUIET_S // 20.0) - 1):
        clock.now += 20.0
        prog.on_step(_sim(k, 1e-3 * k))
    assert len([ln for ln in stream.getvalue().splitlines() if "nothing committed" in ln]) == n
