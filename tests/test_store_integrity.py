"""A run directory is untrusted input: manifest names that point outside it are refused before anything is read,
written or deleted (issue 26, item 1), and a garbage manifest is an error naming the file, not a traceback.
Committed files carry digests that every reader, ``hemosph store verify`` and ``--resume`` check; one writer
at a time holds a run directory's lock (issue 26, items 4 and 6)."""

import json
import os
import re
import shutil
import socket
import subprocess
import sys

import pandas as pd
import pytest
from store_tables import keep_threads, store_tables  # noqa: F401 (keep_threads: autouse)

import hemosph
from hemosph import testing
from hemosph.app import cli
from hemosph.io import store as store_mod
from hemosph.io.store import (
    Recorder,
    Store,
    StoreError,
    StoreLocked,
    WriterLock,
    compact,
    read_checkpoint,
    verify_store,
)

RUN = ["run", "cavity", "--set", "numerics.dx=0.1", "--set", "fluid.nu=0.01", "--set",
       "output.checkpoint_interval=0.05", "--no-progress"]


def _poison(run, victims):
    m = json.loads((run / "manifest.json").read_text())
    m["parts"].setdefault("particles", []).extend(str(v) for v in victims)
    (run / "manifest.json").write_text(json.dumps(m))


def test_resume_with_part_names_outside_the_run_deletes_nothing(tmp_path, compiled):
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hemosph", *RUN, "--t-end", "0.1", "--out", str(run)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    outside = tmp_path / "outside"
    outside.mkdir()
    victim, victim2 = outside / "victim.txt", tmp_path / "victim2.txt"
    victim.write_text("keep me")
    victim2.write_text("keep me too")
    _poison(run, ["../../outside/victim.txt", victim2.resolve()])
    r = subprocess.run([sys.executable, "-m", "hemosph", *RUN, "--t-end", "0.2", "--out", str(run), "--resume"],
                       capture_output=True, text=True)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "manifest.json" in r.stderr and "victim" in r.stderr
    assert victim.read_text() == "keep me" and victim2.read_text() == "keep me too"


def test_readers_and_compact_refuse_part_names_outside_the_run(tmp_path):
    run = testing.write_synthetic_store(tmp_path / "duct", "duct", n_samples=5)
    secret = tmp_path / "secret.parquet"
    secret.write_text("not yours")
    _poison(run, ["../secret.parquet"])
    with pytest.raises(StoreError, match="manifest.json.*secret"):
        hemosph.open_store(run)
    with pytest.raises(StoreError, match="manifest.json"):
        compact(run, tmp_path / "out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("secret*"))


@pytest.mark.parametrize("text", ["", "{", "[1, 2]", '{"parts": {}}', '{"parts": {"../x": []}, "frames": []}',
                                  '{"parts": {}, "frames": [], "last_checkpoint": "/etc/passwd"}'])
def test_garbage_manifest_is_an_error_naming_the_file(tmp_path, text):
    run = testing.write_synthetic_store(tmp_path / "duct", "duct", n_samples=5)
    (run / "manifest.json").write_text(text)
    with pytest.raises(StoreError, match="manifest.json"):
        hemosph.open_store(run)
    r = subprocess.run([sys.executable, "-m", "hemosph", "store", "info", str(run)], capture_output=True, text=True)
    assert r.returncode == 2 and "manifest.json" in r.stderr and "Traceback" not in r.stderr


def _status(run):
    m = json.loads((run / "manifest.json").read_text())
    return m["status"], m.get("message") or ""


def test_a_run_that_crashes_on_a_full_disk_is_not_marked_finished(tmp_path, compiled):
    import resource

    def small_files():  # ulimit -f: writes past 60 kB raise OSError (File too large)
        resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))

    run = tmp_path / "fb"
    r = subprocess.run([sys.executable, "-m", "hemosph", "run", "cavity", "--set", "numerics.dx=0.05",
                        "--set", "fluid.nu=0.01", "--set", "output.frame_interval=0.01", "--set",
                        "tracking.select=all", "--set", "tracking.interval=0.001", "--t-end", "0.5", "--out",
                        str(run), "--no-progress"], capture_output=True, text=True, preexec_fn=small_files)
    assert r.returncode == 1, (r.returncode, r.stderr[-2000:])
    status, message = _status(run)
    assert status == "failed" and "File too large" in message
    assert not (run / "writer.lock").exists()  # a failed close releases the lock


def test_sigterm_closes_the_store_as_interrupted(tmp_path, compiled):
    import signal
    import time

    run = tmp_path / "term"
    proc = subprocess.Popen([sys.executable, "-m", "hemosph", "run", "cavity", "--set", "numerics.dx=0.05",
                             "--set", "fluid.nu=0.01", "--t-end", "50", "--out", str(run), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "frames").is_dir():
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-2000:]
    status, message = _status(run)
    assert status == "interrupted" and "SIGTERM" in message
    assert not (run / "writer.lock").exists()  # an interrupted close releases the lock
    hemosph.open_store(run).frames()  # still readable


def test_a_run_that_dies_of_memory_is_closed_as_failed(tmp_path, compiled, monkeypatch):
    from hemosph.run.solver import Simulation

    calls = {"n": 0}
    advance = Simulation.advance

    def failing(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise MemoryError("simulated out-of-memory")
        return advance(self, *a, **k)

    monkeypatch.setattr(Simulation, "advance", failing)
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01, "output.frame_interval": 0.01})
    with pytest.raises(MemoryError):
        hemosph.simulate(scene, out=tmp_path / "oom", t_end=1.0, progress=False)
    status, message = _status(tmp_path / "oom")
    assert status == "failed" and "MemoryError" in message


# ------------------------------------------------------------------------ digests, verify, fallback, one writer
# (issue 26, item 4 and 6): a corruption matrix over each table's newest part and the newest checkpoint of a
# small duct run, the one-writer lock, and stores written before digests.

# the duct of tests/test_resume.py, all fluid tracked, a checkpoint every 32 steps (dt = 6.25e-5 s) to step
# 176: checkpoints at 128 and 160 are kept, and the last flush (steps 161..176) lies after the newest one
DUCT = {"numerics.dx": 0.0003, "numerics.threads": 1, "tracking.select": "all", "tracking.interval": 0.0005,
        "output.checkpoint_interval": 0.002, "output.frame_interval": 0.005, "output.globals_interval": 0.001,
        "tracking.regions": "{mid = [0.004, 0.005, 0.0, 0.002]}"}
DUCT_T_END = 0.011
DUCT_ARGS = ["duct", *[a for k, v in DUCT.items() for a in ("--set", f"{k}={v}")], "--t-end", str(DUCT_T_END),
             "--no-progress"]
TARGETS = ("frames", "samples", "particles", "events", "globals", "checkpoint")
DAMAGES = ("flipped", "truncated", "deleted")
PROBLEM = {"flipped": "digest mismatch", "truncated": "truncated", "deleted": "missing"}


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """An uninterrupted duct run (its store and its tables)."""
    run = tmp_path_factory.mktemp("integrity") / "pristine"
    hemosph.simulate(hemosph.load_scene("duct", DUCT), out=run, t_end=DUCT_T_END, progress=False)
    return run, store_tables(hemosph.open_store(run))


def _manifest(run):
    return json.loads((run / "manifest.json").read_text())


def _target_file(run, target):
    """The newest part of a table, or the newest checkpoint."""
    m = _manifest(run)
    if target == "checkpoint":
        return run / "checkpoints" / m["last_checkpoint"]
    return run / target / m["parts"][target][-1]


def _damage(path, how):
    data = path.read_bytes()
    if how == "flipped":
        i = len(data) // 2
        path.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:])
    elif how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    else:
        path.unlink()


def _damaged_copy(pristine, tmp_path, target, how):
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    path = _target_file(run, target)
    _damage(path, how)
    return run, path


def _read_target(run, target):
    st = Store(run)
    if target == "checkpoint":
        return read_checkpoint(run)
    if target == "frames":
        return st.frame(int(st.frames().step.iloc[-1]))
    return {"samples": st.samples, "particles": st.particles, "events": st.events, "globals": st.globals}[target]()


@pytest.mark.parametrize("how", DAMAGES)
@pytest.mark.parametrize("target", TARGETS)
def test_a_damaged_part_or_checkpoint_is_refused_by_the_readers_naming_it(pristine, tmp_path, target, how):
    run, path = _damaged_copy(pristine, tmp_path, target, how)
    with pytest.raises(StoreError, match=re.escape(str(path)) + ".*" + PROBLEM[how]):
        _read_target(run, target)


@pytest.mark.parametrize("how", DAMAGES)
@pytest.mark.parametrize("target", TARGETS)
def test_store_verify_names_a_damaged_part_or_checkpoint_and_exits_1(pristine, tmp_path, target, how, capsys):
    run, path = _damaged_copy(pristine, tmp_path, target, how)
    assert cli.main(["store", "verify", str(run)]) == 1
    out = capsys.readouterr().out
    bad = [line for line in out.splitlines() if line.startswith("bad ")]
    assert bad == [f"bad {path}: " + bad[0].split(": ", 1)[1]] and PROBLEM[how] in bad[0], out
    assert "1 bad" in out


def _kept_parts(m, step):
    """{table/name: digest} of the parts a rewind to ``step`` keeps untouched (particles are rewritten)."""
    out = {}
    for table, names in m["parts"].items():
        for name in names:
            rng = store_mod._part_range(name)
            if table != "particles" and rng is not None and rng[1] <= step:
                out[f"{table}/{name}"] = m["digests"][f"{table}/{name}"]
    return out


@pytest.mark.parametrize("how", DAMAGES)
@pytest.mark.parametrize("target", TARGETS)
def test_resume_past_a_damaged_part_or_checkpoint_ends_as_an_uninterrupted_run_or_refuses(pristine, tmp_path,
                                                                                          target, how, capsys):
    run, path = _damaged_copy(pristine, tmp_path, target, how)
    before = _manifest(run)
    rc = cli.main(["run", *DUCT_ARGS, "--out", str(run), "--resume"])
    captured = capsys.readouterr()
    if target == "events":  # the duct's events are all in its first steps, before every checkpoint: no fallback
        assert rc == 2 and "no good checkpoint" in captured.err and str(path) in captured.err, captured.err
        assert _manifest(run) == before  # refused before anything changed: still finished
        assert before["status"] == "finished"
        return
    assert rc == 0, captured.err
    m = _manifest(run)
    resumed = int(re.search(r"resumed from the checkpoint at step (\d+)", captured.out).group(1))
    if target == "checkpoint":  # the older checkpoint, the newest one passed over by name
        assert resumed == 128 and str(path) in captured.err
    else:
        assert resumed == 160
    assert m["status"] == "finished"
    for key, digest in _kept_parts(before, resumed).items():  # nothing good before the checkpoint was touched
        assert m["digests"].get(key) == digest, key
    got = store_tables(Store(run))
    for name, ref in pristine[1].items():
        pd.testing.assert_frame_equal(got[name], ref, check_exact=True, check_categorical=False, obj=name)
    assert verify_store(run)["bad"] == []
    assert not (run / "writer.lock").exists()


def test_flipped_bytes_in_a_samples_part_are_detected(pristine, tmp_path):
    """The issue's reproduction: 64 flipped bytes inside a samples part came back as wrong values
    (up to 5.6e275) from every reader; now every reader refuses the part by name."""
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    part = run / "samples" / _manifest(run)["parts"]["samples"][2]
    data = bytearray(part.read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 64):
        data[i] ^= 0x5A
    part.write_bytes(bytes(data))
    st = Store(run)
    for read in (st.samples, lambda: st.history([1, 2]), lambda: st.dataset("samples"),
                 lambda: st.part_paths("samples"), lambda: st.table("samples")):
        with pytest.raises(StoreError, match=re.escape(str(part)) + ".*digest mismatch"):
            read()
    st.globals()  # the other tables still read


def test_resume_falls_back_past_a_bad_part_between_the_checkpoints(pristine, tmp_path, capsys):
    """A bad part that the newest checkpoint would keep: resume from the older checkpoint instead, dropping the
    bad part and recording it again (it used to be kept into a "finished" store that could not be read)."""
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    part = run / "samples" / "part-0000000136-0000000160.parquet"
    assert part.name in _manifest(run)["parts"]["samples"]
    part.write_bytes(part.read_bytes()[:100])
    assert cli.main(["run", *DUCT_ARGS, "--out", str(run), "--resume"]) == 0
    captured = capsys.readouterr()
    assert "resumed from the checkpoint at step 128" in captured.out
    assert "ckpt-0000000160.npz" in captured.err and str(part) in captured.err
    got = store_tables(Store(run))
    for name, ref in pristine[1].items():
        pd.testing.assert_frame_equal(got[name], ref, check_exact=True, check_categorical=False, obj=name)
    assert verify_store(run)["bad"] == []


def test_resume_with_no_good_checkpoint_is_refused_and_the_finished_store_is_untouched(pristine, tmp_path):
    """A corrupt newest checkpoint used to fail resume with BadZipFile and flip a finished store to "running";
    with both checkpoints bad it is refused by name, the store left as it was."""
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    for p in sorted((run / "checkpoints").glob("ckpt-*.npz")):
        _damage(p, "flipped")
    files = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    r = subprocess.run([sys.executable, "-m", "hemosph", "run", *DUCT_ARGS, "--out", str(run),
                        "--resume"], capture_output=True, text=True)
    assert r.returncode == 2 and "no good checkpoint" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "ckpt-0000000128.npz" in r.stderr and "ckpt-0000000160.npz" in r.stderr
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == files
    assert _manifest(run)["status"] == "finished"
    with pytest.raises(StoreError, match="ckpt-0000000160.npz"):
        read_checkpoint(run)
    with pytest.warns(UserWarning) as warned, pytest.raises(StoreError, match="no good"):
        read_checkpoint(run, fallback=True)
    assert ["ckpt-0000000160.npz" in str(w.message) for w in warned] == [True, False]


def test_read_checkpoint_falls_back_to_the_older_one_when_asked(pristine, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    _damage(run / "checkpoints" / "ckpt-0000000160.npz", "truncated")
    with pytest.warns(UserWarning, match="ckpt-0000000160.npz.*truncated"):
        assert read_checkpoint(run, fallback=True)[0] == 128


def test_repeated_reads_do_not_hash_a_part_again(pristine, tmp_path, monkeypatch):
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    hashed = []
    digest = store_mod._file_digest
    monkeypatch.setattr(store_mod, "_file_digest", lambda p: hashed.append(p) or digest(p))
    Store(run).samples()
    n = len(hashed)
    assert n == len(_manifest(run)["parts"]["samples"])
    Store(run).samples()
    Store(run).history([3])
    assert len(hashed) == n  # cached on path, size, mtime, inode, ctime
    part = run / "samples" / _manifest(run)["parts"]["samples"][0]
    data = part.read_bytes()
    os.utime(part, ns=(0, 0))  # a touched file is hashed again
    Store(run).samples()
    assert len(hashed) == n + 1
    part.write_bytes(data)


# --------------------------------------------------------------------------------------------- old stores
def _strip_digests(run):
    m = _manifest(run)
    del m["digests"]
    (run / "manifest.json").write_text(json.dumps(m))


def test_a_store_written_before_digests_opens_and_is_reported_unverified(pristine, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    _strip_digests(run)
    got = store_tables(Store(run))
    for name, ref in pristine[1].items():
        pd.testing.assert_frame_equal(got[name], ref, check_exact=True, check_categorical=False, obj=name)
    assert read_checkpoint(run)[0] == 160
    assert cli.main(["store", "verify", str(run)]) == 0
    out = capsys.readouterr().out
    assert "0 good" in out and "0 bad" in out and "unverified" in out
    # a damaged old part: no digest to compare, but the reader still names it
    part = run / "samples" / _manifest(run)["parts"]["samples"][-1]
    _damage(part, "truncated")
    with pytest.raises(StoreError, match=re.escape(str(part)) + ".*unreadable"):
        Store(run).samples()
    assert cli.main(["store", "verify", str(run)]) == 1
    assert f"bad {part}: unreadable" in capsys.readouterr().out
    # resume rewinds past it (it lies after the newest checkpoint) and the new parts get digests
    assert cli.main(["run", *DUCT_ARGS, "--out", str(run), "--resume"]) == 0
    m = _manifest(run)
    assert m["status"] == "finished" and "samples/part-0000000168-0000000176.parquet" in m["digests"]
    got = store_tables(Store(run))
    for name, ref in pristine[1].items():
        pd.testing.assert_frame_equal(got[name], ref, check_exact=True, check_categorical=False, obj=name)


def test_garbage_digests_in_a_manifest_are_an_error_naming_the_file(pristine, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    m = _manifest(run)
    m["digests"]["../samples/part-0000000000-0000000008.parquet"] = m["digests"].popitem()[1]
    (run / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(StoreError, match="manifest.json.*digest entry"):
        Store(run)


def test_compact_checks_its_source_and_records_digests(pristine, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    out = compact(run, tmp_path / "compacted")
    assert verify_store(out)["bad"] == [] and verify_store(out)["unverified"] == []
    _damage(run / "globals" / _manifest(run)["parts"]["globals"][0], "flipped")
    with pytest.raises(StoreError, match="globals.*digest mismatch"):
        compact(run, tmp_path / "compacted2")


# ------------------------------------------------------------------------------------------------ one writer
def _holder_process(run):
    """A python process that takes ``run``'s writer lock and waits on its stdin."""
    code = ("import sys; from hemosph.io.store import WriterLock; WriterLock(sys.argv[1], 'test holder').acquire(); "
            "print('locked', flush=True); sys.stdin.read()")
    proc = subprocess.Popen([sys.executable, "-c", code, str(run)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_a_second_writer_into_the_same_out_is_refused_naming_the_holder(pristine, tmp_path, capsys):
    """Two runs into one --out both said "finished" and only the second's results remained; a simultaneous
    start crashed on a temp file.  Now the second writer (run, resume or compact) is refused by the lock."""
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    proc = _holder_process(fresh)
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    try:
        assert cli.main(["run", *DUCT_ARGS, "--out", str(fresh)]) == 2
        err = capsys.readouterr().err
        assert f"pid {proc.pid}" in err and socket.gethostname() in err and "writer.lock" in err
        assert not (fresh / "manifest.json").exists() and not (fresh / "scene.toml").exists()
        with pytest.raises(StoreLocked, match=f"pid {proc.pid}"):
            compact(run, fresh)
    finally:
        proc.communicate("")
    proc = _holder_process(run)
    try:
        before = _manifest(run)
        assert cli.main(["run", *DUCT_ARGS, "--out", str(run), "--resume"]) == 2
        assert f"pid {proc.pid}" in capsys.readouterr().err
        assert _manifest(run) == before  # still finished
    finally:
        proc.communicate("")
    # the holder exited without releasing its lock (as a killed writer does): the lock is stale, taken over
    with pytest.warns(UserWarning, match=f"taking over a stale writer lock of pid {proc.pid}"):
        assert cli.main(["run", *DUCT_ARGS, "--out", str(run), "--resume"]) == 0
    assert not (run / "writer.lock").exists()


def test_a_writer_in_the_same_process_is_refused_too(tmp_path):
    with Recorder(tmp_path / "run", "") as rec:
        with pytest.raises(StoreLocked, match=f"pid {os.getpid()}"):
            Recorder(tmp_path / "run", "", resume=True)
        rec.add_globals({"step": 0, "t": 0.0})
    assert not (tmp_path / "run" / "writer.lock").exists()


def test_a_stale_lock_of_a_dead_writer_is_taken_over_with_a_warning(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # its pid is no longer alive
    run = tmp_path / "run"
    run.mkdir()
    (run / "writer.lock").write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(),
                                                 "started": "2026-01-01T00:00:00+00:00"}))
    with pytest.warns(UserWarning, match=f"stale writer lock of pid {dead.pid}"):
        rec = Recorder(run, "")
    assert json.loads((run / "writer.lock").read_text())["pid"] == os.getpid()
    rec.close()
    assert not (run / "writer.lock").exists()


def test_a_lock_of_another_host_is_never_taken_as_stale(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "writer.lock").write_text(json.dumps({"pid": 1, "host": "elsewhere.example", "started": "then"}))
    with pytest.raises(StoreLocked, match="elsewhere.example"):
        WriterLock(run).acquire()


def test_the_lock_is_released_when_a_run_fails_or_its_close_fails(tmp_path, monkeypatch):
    with pytest.raises(RuntimeError, match="blew up"):
        with Recorder(tmp_path / "a", "") as rec:
            rec.add_globals({"step": 0, "t": 0.0})
            raise RuntimeError("solver blew up")
    assert not (tmp_path / "a" / "writer.lock").exists()
    rec = Recorder(tmp_path / "b", "")
    rec.add_globals({"step": 0, "t": 0.0})

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(store_mod, "_write_parquet_atomic", full_disk)
    with pytest.raises(OSError, match="No space"):
        rec.close()
    assert not (tmp_path / "b" / "writer.lock").exists()
    monkeypatch.undo()
    assert Store(tmp_path / "b").status == "failed"


def test_store_verify_exit_codes_for_no_store_a_lost_and_a_garbage_manifest(pristine, tmp_path, capsys):
    assert cli.main(["store", "verify", str(tmp_path / "nope")]) == 2  # not a store: a usage error
    assert "manifest.json not found" in capsys.readouterr().err
    run = tmp_path / "run"
    shutil.copytree(pristine[0], run)
    assert cli.main(["store", "verify", str(run)]) == 0
    assert "0 bad" in capsys.readouterr().out
    (run / "manifest.json").write_text('{"parts": {}')
    assert cli.main(["store", "verify", str(run)]) == 1
    assert f"bad {run / 'manifest.json'}" in capsys.readouterr().out
    (run / "manifest.json").unlink()
    assert cli.main(["store", "verify", str(run)]) == 1
    assert f"bad {run / 'manifest.json'}: missing" in capsys.readouterr().out


def test_a_lock_whose_pid_was_reused_by_a_later_process_is_stale(tmp_path):
    """A pid alive again (reused, as after a reboot) but started after the lock was taken is not its writer."""
    import time

    other = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        run = tmp_path / "run"
        run.mkdir()
        lock = {"pid": other.pid, "host": socket.gethostname(), "started": "an hour ago"}
        (run / "writer.lock").write_text(json.dumps({**lock, "started_unix": time.time()}))
        with pytest.raises(StoreLocked, match=f"pid {other.pid}"):  # taken after the process started: held
            WriterLock(run).acquire()
        (run / "writer.lock").write_text(json.dumps({**lock, "started_unix": time.time() - 3600}))
        with pytest.warns(UserWarning, match="stale writer lock"):
            held = WriterLock(run).acquire()
        held.release()
        assert not (run / "writer.lock").exists()
    finally:
        other.communicate(b"")
