"""End-to-end runs through the CLI and the Python API, store round trips, and the guards."""

import subprocess
import sys

import numpy as np
import pytest

import hemosph
from hemosph.run.diagnostics import Unstable


def test_cli_run_writes_a_readable_store(tmp_path, compiled):
    out = tmp_path / "cav"
    r = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "run", "cavity", "--set", "fluid.nu=0.01",
                        "--set", "numerics.dx=0.05", "--set", "output.frame_interval=0.05", "--t-end", "0.2",
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "finished:" in r.stdout and "sim" in r.stderr  # the progress bar went to stderr
    st = hemosph.open_store(out)
    assert st.status == "finished"
    fr = st.frames()
    assert fr.t.iloc[0] == 0.0 and fr.t.iloc[-1] == pytest.approx(0.2, abs=1e-3) and len(fr) >= 4
    snap = st.snapshot(0.1)
    assert {"id", "kind", "x", "y", "u", "v", "rho", "p"} <= set(snap.columns)
    assert set(snap.kind.astype(str)) == {"fluid", "wall", "ghost"}
    assert snap.id.is_unique
    assert hemosph.load_scene(out / "scene.toml").numerics.dx == 0.05
    g = st.globals()
    assert g.t.is_monotonic_increasing and (g.kinetic_energy > 0).iloc[1:].all()
    # a second run into the same directory is refused rather than mixed in
    r2 = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "run", "cavity", "--set", "numerics.dx=0.05",
                         "--t-end", "0.01", "--out", str(out)], capture_output=True, text=True)
    assert r2.returncode == 2 and "already holds a store" in r2.stderr


def test_simulate_snapshot_matches_solver_state(tmp_path, compiled):
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05, "fluid.nu": 0.01, "output.frame_interval": 0.1})
    res = hemosph.simulate(scene, out=tmp_path / "r", t_end=0.1, progress=False)
    sim = hemosph.Simulation(scene)
    sim.advance(0.1)
    snap = hemosph.open_store(res.out).snapshot(0.1).sort_values("id")
    order = np.argsort(sim.P.id)
    assert np.array_equal(snap.x.to_numpy(), sim.P.x[order])
    assert np.array_equal(snap.u.to_numpy(), sim.P.u[order])


def test_unstable_time_step_stops_with_a_clear_error(tmp_path, compiled):
    """A time-step factor far above the CFL limit: the guard stops the run, names step, time and guard,
    and no NaN reaches the store."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05, "fluid.nu": 0.01, "numerics.cfl": 5.0,
                                          "numerics.force_factor": 50.0, "output.frame_interval": 0.01})
    with pytest.raises(Unstable) as e:
        hemosph.simulate(scene, out=tmp_path / "bad", t_end=5.0, progress=False)
    msg = str(e.value)
    assert "guard" in msg and "step" in msg and "t = " in msg and "Hint" in msg
    st = hemosph.open_store(tmp_path / "bad")
    assert st.status == "failed" and "guard" in st.manifest["message"]
    for t in st.frames().t:
        s = st.snapshot(t)
        assert np.isfinite(s[["x", "y", "u", "v", "rho", "p"]].to_numpy()).all()


def test_cli_unstable_exits_nonzero(tmp_path, compiled):
    r = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "run", "cavity", "--set", "numerics.dx=0.05",
                        "--set", "fluid.nu=0.01", "--set", "numerics.cfl=5", "--set", "numerics.force_factor=50",
                        "--t-end", "5", "--out", str(tmp_path / "u"), "--no-progress"], capture_output=True, text=True)
    assert r.returncode == 3
    assert "run stopped by guard" in r.stderr


def test_density_guard_trips_on_low_sound_speed(compiled):
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.05, "fluid.nu": 0.01, "numerics.c_factor": 0.5,
                                          "guards.max_density_variation": 0.05})
    sim = hemosph.Simulation(scene)
    with pytest.raises(Unstable, match="guard 'density'"):
        sim.advance(3.0)


def test_clumping_guard_trips_on_tensile_instability(tmp_path, compiled):
    """A strongly negative background pressure (p_b = -20 Pa against c^2 rho0 = 100 Pa) puts the whole
    fluid in tension: particles pair up (tensile instability) within a few hundred steps.  The clumping
    guard stops the run with both particle ids, the distance in dx and a hint; the store stays readable."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01, "numerics.background_pressure": -20.0,
                                          "guards.min_pair_distance": 0.5, "guards.max_density_variation": 0.9,
                                          "output.frame_interval": 0.05})
    with pytest.raises(Unstable) as e:
        hemosph.simulate(scene, out=tmp_path / "clump", t_end=5.0, progress=False)
    assert e.value.guard == "clumping"
    msg = str(e.value)
    assert "run stopped by guard 'clumping'" in msg and f"step {e.value.step}" in msg
    assert f"fluid particles {e.value.pid} and " in msg
    assert "dx apart, below guards.min_pair_distance = 0.5 dx" in msg
    assert "Hint: particles pair up or clump" in msg and "numerics.background_pressure" in msg
    st = hemosph.open_store(tmp_path / "clump")
    assert st.status == "failed" and "clumping" in st.manifest["message"]
    assert len(st.frames()) >= 2


def test_clumping_guard_names_the_closest_pair(compiled):
    """Two fluid particles placed 0.2 dx apart: the first check after the neighbour list exists trips
    with exactly that pair and distance; with the guard off (0) the same state passes."""
    from hemosph.setup import builders

    for limit in (0.5, 0.0):
        scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01,
                                              "guards.min_pair_distance": limit})
        lay = builders.build(scene)
        P = lay.particles
        f = np.flatnonzero(P.kind == 0)
        a, b = f[40], f[41]  # lattice neighbours along x
        P.x[b] = P.x[a] + 0.02
        ids = {int(P.id[a]), int(P.id[b])}
        sim = hemosph.Simulation(scene, lay)
        sim._neighbors(force=True)
        if limit == 0:
            sim.check_guards()
            continue
        with pytest.raises(Unstable, match="guard 'clumping'") as e:
            sim.check_guards()
        assert e.value.pid in ids and "0.2 dx apart" in str(e.value)
        assert sim.min_pair_distance == pytest.approx(0.2)


def test_particle_flung_far_away_stops_with_a_guard(compiled):
    """A fluid particle thrown 1e8 m away between two guard checks: the next neighbour build stops the run
    with a guard (penetration, seen by the guard scan it triggers), not a MemoryError."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01})
    sim = hemosph.Simulation(scene)
    sim.step()
    f = np.flatnonzero(sim.P.kind == 0)[0]
    sim.P.x[f] = 1e8
    with pytest.raises(Unstable) as e:
        sim.step()
    assert e.value.guard == "penetration"
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01, "guards.penetration": False})
    sim = hemosph.Simulation(scene)
    sim.step()
    sim.P.x[f] = 1e8
    with pytest.raises(Unstable, match="no neighbour list") as e:
        sim.step()
    assert e.value.guard == "spread"
