"""A run directory is untrusted input: manifest names that point outside it are refused before anything is read,
written or deleted (issue 26, item 1), and a garbage manifest is an error naming the file, not a traceback."""

import json
import subprocess
import sys

import pytest

import hemosph
from hemosph import testing
from hemosph.io.store import StoreError, compact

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
