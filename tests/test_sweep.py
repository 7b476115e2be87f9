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


# --- the sweep's own cluster (issue 26) -----------------------------------------------------------
@pytest.fixture(scope="module")
def sweep_cluster():
    """The cluster run_sweep starts when no --scheduler is given (one worker), with a client that holds
    its credentials, and the pids of the processes it runs in (this one: scheduler and nanny; the worker)."""
    from distributed import Client

    from hemosph.app.sweep_cluster import local_cluster

    cluster = local_cluster(1)
    client = Client(cluster)
    pids = [os.getpid(), *client.run(os.getpid).values()]
    yield cluster, client, pids
    client.close()
    cluster.close()


def _listening_ports(pids):
    import psutil

    return {c.laddr.port for pid in pids for c in psutil.Process(pid).net_connections("tcp") if c.status == "LISTEN"}


def _comm_ports(cluster, client):
    info = client.scheduler_info()
    addrs = [cluster.scheduler_address, *info["workers"], *(w["nanny"] for w in info["workers"].values())]
    assert all(a.startswith("tls://127.0.0.1:") for a in addrs), addrs
    return {int(a.rsplit(":", 1)[1]) for a in addrs}


def test_unauthenticated_client_refused_by_the_sweep_cluster(sweep_cluster):
    """Issue 26: an outside Client(...).run(...) ran code on the sweep's workers.  Now a plain tcp:// client and
    a tls:// client with other credentials are refused, while the sweep's own client runs code there."""
    from distributed import Client
    from distributed.security import Security

    cluster, client, pids = sweep_cluster
    assert client.run(os.getpid)  # the sweep's client: allowed
    port = cluster.scheduler_address.rsplit(":", 1)[1]
    for addr, security in ((f"tcp://127.0.0.1:{port}", None), (f"tls://127.0.0.1:{port}", Security.temporary())):
        with pytest.raises((OSError, TimeoutError)):
            outsider = Client(addr, security=security, timeout=5)
            outsider.run(os.getpid)  # reached only if the connection was accepted: the defect
    # every comm that listens (scheduler, nanny, worker) refuses a plain tcp:// peer, not only the scheduler
    import asyncio

    from distributed.comm import connect

    async def plain(port):
        comm = await connect(f"tcp://127.0.0.1:{port}", timeout=5)
        await comm.write({"op": "identity"})
        return await comm.read()

    for p in _comm_ports(cluster, client):
        with pytest.raises(OSError):  # CommClosedError is an OSError
            asyncio.run(plain(p))


def test_no_http_port_open_by_the_sweep_cluster(sweep_cluster):
    """Issue 26: with the dashboard off the scheduler still served HTTP on 127.0.0.1:8787 (and each worker on a
    port of its own).  Now the processes of the cluster listen only on their TLS comm ports."""
    cluster, client, pids = sweep_cluster
    assert _listening_ports(pids) == _comm_ports(cluster, client)
    assert "dashboard" not in client.scheduler_info()["services"] and cluster.dashboard_link == ""


def test_unreachable_scheduler_is_a_clean_error(tmp_path):
    """Issue 26: an unreachable --scheduler gave a traceback after 30 s.  Now: exit 2 and one line naming
    --scheduler and the address, within the connect timeout (the bound here is only a generous safety net)."""
    import socket

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    addr = f"tcp://127.0.0.1:{port}"
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    r = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "sweep", str(f), "--out", str(tmp_path / "o"),
                        "--scheduler", addr], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "--scheduler" in r.stderr and addr in r.stderr and "Traceback" not in r.stderr
    assert f"within {S.CONNECT_TIMEOUT_S:g} s" in r.stderr


def test_sweep_without_cryptography_names_the_extra(tmp_path):
    """The local cluster's TLS credentials need cryptography (Security.temporary()); without it the sweep is a
    clean error naming the extra, not distributed's ImportError traceback."""
    f = tmp_path / "s.toml"
    f.write_text('[sweep]\nscene = "cavity"\nt_end = 0.01\n[base]\n"numerics.dx" = 0.1\n[[tasks]]\n"fluid.nu" = 0.01\n')
    code = ("import sys; sys.modules['cryptography'] = None\n"
            "from hemosph.app.cli import main\n"
            f"sys.exit(main(['sweep', {str(f)!r}, '--out', {str(tmp_path / 'o')!r}]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "cryptography" in r.stderr and "hemosph[sweep]" in r.stderr
