"""hemosph.app.sweep: sweep files, tasks on a 2-worker LocalCluster, and the results table."""

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from hemosph.app import sweep as S

TINY = """
[sweep]
name = "tiny"
scene = "cavity"
t_end = 0.05
errors = ["ghia", "steadiness"]
workers = 2

[base]
"fluid.nu" = 1e-3
numerics.dx = 0.1
output.frame_interval = 0.01

[[tasks]]
"numerics.eos" = "relative"

[[tasks]]
"numerics.eos" = "absolute"

[[tasks]]                  # a bad scene value: the task fails, its row names the key
"numerics.dx" = -0.01

[[tasks]]                  # a density guard no run can meet: the guard stops it at its first check
guards = { max_density_variation = 1e-12 }
"""


def _parse(text):
    import tomllib

    return S.parse_sweep(tomllib.loads(text))


def test_grid_is_the_cartesian_product_in_file_order():
    sw = _parse('[sweep]\nscene = "cavity"\nt_end = 1.0\n[grid]\n"numerics.dx" = [0.1, 0.05]\n'
                'numerics.eos = ["absolute", "relative"]\n')
    assert sw.tasks == [{"numerics.dx": 0.1, "numerics.eos": "absolute"},
                        {"numerics.dx": 0.1, "numerics.eos": "relative"},
                        {"numerics.dx": 0.05, "numerics.eos": "absolute"},
                        {"numerics.dx": 0.05, "numerics.eos": "relative"}]
    ov = sw.overrides(3)
    assert ov["run.t_end"] == 1.0 and ov["numerics.threads"] == 1 and ov["output.progress"] is False
    assert sw.varying_keys() == ["numerics.dx", "numerics.eos"]


@pytest.mark.parametrize("text, key", [
    ('[sweep]\nscene = "cavity"\nbogus = 1\n[grid]\n"numerics.dx" = [0.1]\n', "sweep.bogus"),
    ('[sweep]\n[grid]\n"numerics.dx" = [0.1]\n', "sweep.scene"),
    ('[sweep]\nscene = "cavity"\n[grid]\n"numerics.dx" = 0.1\n', "grid.numerics.dx"),
    ('[sweep]\nscene = "cavity"\n[grid]\ndx = [0.1]\n', "grid.dx"),
    ('[sweep]\nscene = "cavity"\n', "grid/tasks"),
    ('[sweep]\nscene = "cavity"\n[grid]\n"numerics.dx" = [0.1]\n[[tasks]]\n"numerics.dx" = 0.1\n', "grid/tasks"),
    ('[sweep]\nscene = "cavity"\nerrors = ["nope"]\n[[tasks]]\n"numerics.dx" = 0.1\n', "sweep.errors"),
    ('[sweep]\nscene = "cavity"\nt_end = -1\n[[tasks]]\n"numerics.dx" = 0.1\n', "sweep.t_end"),
    ('[sweep]\nscene = "cavity"\nworkers = 0\n[[tasks]]\n"numerics.dx" = 0.1\n', "sweep.workers"),
    ('[sweep]\nscene = "channel"\nerrors = ["ghia"]\n[[tasks]]\n"numerics.dx" = 0.1\n', "sweep.errors"),
    ('[sweep]\nscene = "cavity"\n[base]\n"numerics.dxx" = 1\n[[tasks]]\n"numerics.dx" = 0.1\n', "numerics.dxx"),
    ('[sweep]\nscene = "cavity"\n[extra]\n[[tasks]]\n"numerics.dx" = 0.1\n', "extra"),
])
def test_bad_sweep_files_name_the_key(text, key):
    with pytest.raises(S.SweepError) as e:
        _parse(text)
    assert key in str(e.value)


def test_tasks_must_be_tables():
    with pytest.raises(S.SweepError, match=r"tasks\[1\]"):
        S.parse_sweep({"sweep": {"scene": "cavity"}, "tasks": [{"numerics.dx": 0.1}, 3]})
    with pytest.raises(S.SweepError, match="tasks: must be a non-empty array"):
        S.parse_sweep({"sweep": {"scene": "cavity"}, "tasks": 3})


def test_sweep_on_a_local_cluster_survives_failed_tasks(tmp_path, compiled):
    """Four tiny cavity tasks on a 2-worker LocalCluster: two finish with Ghia figures, one has a bad scene
    value and one trips a guard; the table (Parquet = CSV) has one row per task with the reasons."""
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    out = tmp_path / "out"
    lines = []
    df = S.run_sweep(S.load_sweep(f), out, echo=lines.append)
    assert list(df.task) == [0, 1, 2, 3]
    assert list(df.status) == ["finished", "finished", "bad_scene", "unstable"]
    assert "numerics.dx" in df.message[2] and "> 0" in df.message[2]
    assert "guard 'density'" in df.message[3] and "step" in df.message[3]
    ok = df[df.status == "finished"]
    for c in ("ghia_rms_u", "ghia_rms_v", "ghia_rms", "ke_rel_change", "wall_s", "particle_steps_per_s"):
        assert np.isfinite(ok[c].astype(float)).all() and (ok[c] > 0).all(), c
    assert (ok.t >= 0.05 - 1e-9).all() and (ok.n_particles > ok.n_fluid).all()
    assert list(df["numerics.eos"][:2]) == ["relative", "absolute"]
    assert json.loads(df.overrides[0])["numerics.threads"] == 1
    assert os.getpid() not in set(df.worker_pid)  # the tasks ran in the cluster's worker processes
    # the table on disk: Parquet and CSV agree with the returned frame
    pq = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    assert list(pq.status) == list(csv.status) == list(df.status)
    assert np.allclose(pq.ghia_rms_u[:2], csv.ghia_rms_u[:2])
    # each task has its own run directory; the finished ones hold readable stores
    import hemosph

    for r in ok.itertuples():
        assert hemosph.open_store(r.run_dir).status == "finished"
    assert all((out / d.split("/")[-1] / "result.json").is_file() for d in df.run_dir)
    # progress: a start line, one line per task as it finishes, a summary
    assert len(lines) == 6 and sum("task" in s for s in lines[1:5]) == 4 and "2 of 4 tasks finished" in lines[-1]
    # the same tasks again (here in this process): finished ones are reused, the failed ones rerun
    rows = [S.run_task(spec) for spec in S.task_specs(S.load_sweep(f), out)]
    assert [r["status"] for r in rows] == list(df.status)
    assert "reused" in rows[0]["message"] and "reused" not in rows[2]["message"]
    assert rows[0]["wall_s"] == df.wall_s[0]


def test_cli_sweep_rejects_a_bad_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[sweep]\nscene = "cavity"\n[grid]\n"numerics.dx" = 0.1\n')
    r = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "sweep", str(f), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "grid.numerics.dx" in r.stderr and "list" in r.stderr
