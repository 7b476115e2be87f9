"""Checkpoints and ``hemosph run ... --resume``: a run killed with SIGKILL at a random moment and resumed
from its last checkpoint ends with the rows of an uninterrupted run, bit for bit; the killed store opens
and holds every part committed before the kill."""

import json
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from store_tables import assert_finished_like, keep_threads, store_tables  # noqa: F401 (keep_threads: autouse)

import hemosph
from hemosph.app import cli
from hemosph.io.store import StoreError, read_checkpoint

# the duct of the hemosph_store fixture, all fluid tracked, a checkpoint every 32 steps (dt = 6.25e-5 s)
SET = {"numerics.dx": 0.0003, "numerics.threads": 1, "tracking.select": "all", "tracking.interval": 0.0005,
       "output.checkpoint_interval": 0.002, "output.frame_interval": 0.005, "output.globals_interval": 0.001,
       "tracking.regions": "{mid = [0.004, 0.005, 0.0, 0.002]}"}
T_END = 0.04
ARGS = ["duct", *[a for k, v in SET.items() for a in ("--set", f"{k}={v}")], "--t-end", str(T_END), "--no-progress"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("resume") / "reference"
    scene = hemosph.load_scene("duct", SET)
    hemosph.simulate(scene, out=out, t_end=T_END, progress=False)
    return store_tables(hemosph.open_store(out))


def _last_checkpoint(run):
    try:
        return json.loads((run / "manifest.json").read_text()).get("last_checkpoint")
    except (OSError, json.JSONDecodeError):
        return None


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """A CLI run killed with SIGKILL at a random moment: after a checkpoint drawn at random from the run's
    first three quarters, plus a random fraction of one checkpoint interval (measured on this machine), so
    the kill lands inside the run on a fast or a slow machine with at least three checkpoints to spare.
    Returns (run dir, a copy of it as the kill left it, the delay after the first checkpoint)."""
    base = tmp_path_factory.mktemp("killed")
    run = base / "run"
    every = round(SET["output.checkpoint_interval"] / 6.25e-5)  # steps per checkpoint
    n_ckpt = round(T_END / 6.25e-5) // every
    target = random.randint(2, n_ckpt - 4) * every  # a checkpoint step with >= 4 to go
    proc = subprocess.Popen([sys.executable, "-m", "hemosph.app.cli", "run", *ARGS, "--out", str(run)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    hemosph.Simulation(hemosph.load_scene("duct", SET)).step()  # compile here meanwhile, for the reference
    seen = []
    deadline = time.time() + 600
    delay = 0.0
    try:
        while time.time() < deadline and proc.poll() is None:
            c = _last_checkpoint(run)
            if c and (not seen or c != seen[-1][0]):
                seen.append((c, time.time()))
                if int(c[5:15]) >= target and len(seen) >= 2:  # ckpt-{step:010d}.npz
                    (c0, t0), (c1, t1) = seen[-2], seen[-1]
                    interval = (t1 - t0) / max(1, (int(c1[5:15]) - int(c0[5:15])) // every)
                    time.sleep(random.uniform(0.0, interval))
                    delay = time.time() - seen[0][1]
                    break
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        out = proc.communicate()[0].decode()
    if proc.returncode != -signal.SIGKILL or len(seen) < 2:
        pytest.fail(f"the run was not killed mid-run (rc {proc.returncode}, target step {target}, "
                    f"checkpoints {seen}):\n{out}")
    snapshot = base / "as-killed"
    shutil.copytree(run, snapshot)
    return run, snapshot, delay


def test_killed_store_opens_and_holds_every_committed_part(killed, reference):
    _, snap, delay = killed
    st = hemosph.open_store(snap)
    assert st.status == "running"  # killed: never closed
    last = st.manifest["last_committed_step"]
    assert last is not None, f"nothing committed before the kill ({delay:.2f} s after the first checkpoint)"
    for table, names in st.manifest["parts"].items():
        for name in names:  # every listed part is there, whole
            assert (snap / table / name).is_file()
    tabs = store_tables(st)
    for name in ("samples", "events", "frames", "globals"):
        ref = reference[name]
        ref = ref[ref.step <= last].reset_index(drop=True)
        got = tabs[name]
        if name == "globals":  # columns a killed part may lack read as missing: compare those it has
            ref = ref[got.columns]
        pd.testing.assert_frame_equal(got, ref, check_exact=True, check_categorical=False)
    assert read_checkpoint(snap) is not None


def test_resume_gives_the_rows_of_an_uninterrupted_run(killed, reference, capsys):
    run, _, delay = killed
    assert cli.main(["run", *ARGS, "--out", str(run), "--resume"]) == 0
    assert "resumed from" in capsys.readouterr().out
    assert_finished_like(hemosph.open_store(run), reference, f"(killed {delay:.2f} s after the first checkpoint)")


def test_resume_refuses_another_scene(killed, capsys):
    run, _, _ = killed
    assert cli.main(["run", *ARGS, "--out", str(run), "--resume", "--set", "fluid.nu=2e-5"]) == 2
    assert "fluid.nu" in capsys.readouterr().err


def _checkpointed_twin(scene, t):
    """A run advanced to t, and a fresh Simulation restored from its checkpoint (through a JSON round trip
    of the state, as the store keeps it): (a, b, arrays)."""
    a = hemosph.Simulation(scene)
    a.advance(t)
    arrays, state = a.checkpoint_state()
    arrays = {k: np.array(v) for k, v in arrays.items()}
    state = json.loads(json.dumps(state))
    a.rebuild_neighbors()
    b = hemosph.Simulation(scene)
    b.restore(arrays, state)
    return a, b, arrays


def test_checkpoint_state_restores_the_simulation_bit_for_bit():
    scene = hemosph.load_scene("duct", {**SET, "numerics.reorder_every": 3})
    a, b, _ = _checkpointed_twin(scene, 0.004)
    for sim in (a, b):
        sim.events = []
        sim.advance(0.008)
    assert a.step_count == b.step_count and a.t == b.t and a.next_id == b.next_id
    for k, v in a.P.arrays().items():
        np.testing.assert_array_equal(getattr(b.P, k), v, err_msg=k)
    assert a.events == b.events and a.particles_table().keys() == b.particles_table().keys()
    for k, v in a.particles_table().items():
        np.testing.assert_array_equal(b.particles_table()[k], v, err_msg=k)
    assert a.ledger == b.ledger


def test_resume_without_a_store_is_refused_unless_asked_to_start(tmp_path):
    scene = hemosph.load_scene("duct", {**SET, "output.checkpoint_interval": 0.0})
    out = tmp_path / "run"
    with pytest.raises(StoreError, match="nothing to resume"):  # used to start a fresh run silently
        hemosph.simulate(scene, out=out, t_end=0.002, progress=False, resume=True)
    r = hemosph.simulate(scene, out=out, t_end=0.002, progress=False, resume=True, start_if_missing=True)
    assert r.resumed_from is None and r.status == "finished"
    rows = len(hemosph.open_store(out).samples())
    r = hemosph.simulate(scene, out=out, t_end=0.002, progress=False, resume=True)  # no checkpoint: from 0
    assert r.resumed_from is None
    st = hemosph.open_store(out)
    assert len(st.samples()) == rows and not st.samples().duplicated(["id", "step"]).any()
    assert st.particles().id.is_unique
    assert isinstance(Path(out), Path)


def test_resume_refuses_a_store_whose_manifest_is_gone_but_checkpoints_remain(killed, tmp_path):
    _, snap, _ = killed  # the store as the kill left it (two checkpoints or more)
    run = tmp_path / "copy"
    shutil.copytree(snap, run)
    (run / "manifest.json").unlink()
    assert list((run / "checkpoints").glob("ckpt-*.npz"))
    r = subprocess.run([sys.executable, "-m", "hemosph", "run", *ARGS, "--out", str(run), "--resume",
                        "--start-if-missing"], capture_output=True, text=True)
    assert r.returncode == 2 and "manifest.json is missing" in r.stderr


def test_checkpoint_restores_a_shifting_run_bit_for_bit(compiled):
    """The cavity's default shifts particles and corrects the density with the previous step's shift: the
    checkpoint carries that shift (sim_last_shift), so the continuation is bit for bit, reorders included."""
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01, "numerics.reorder_every": 2})
    assert scene.numerics.shifting == "fickian"
    a, b, arrays = _checkpointed_twin(scene, 0.3)
    assert np.abs(arrays["sim_last_shift"]).max() > 0
    for sim in (a, b):
        sim.advance(0.6)
    assert a.step_count == b.step_count and a.t == b.t
    for k, v in a.P.arrays().items():
        np.testing.assert_array_equal(getattr(b.P, k), v, err_msg=k)
