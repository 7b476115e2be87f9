"""Kill-and-resume trials (issue 26): a ``hemosph run`` stopped by SIGKILL, SIGTERM or SIGINT at a random step
or at a named commit point of its store, then ``--resume``d, ends with the rows of an uninterrupted run, bit for
bit; the stopped store opens (where it has a manifest), holds no row twice, and every row it holds is the
uninterrupted run's.

The run is tests/kill_child.py: the CLI in a child process that signals itself at the chosen point (the N-th
file commit of the store, or step N).  The commit points are named by what was just committed, resolved
against the commit sequence of the reference run (recorded in this process), so they follow the store's
commit order if it changes.  tests/test_resume.py has the SIGKILL at a random wall-clock moment.
"""

import random
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from store_tables import assert_finished_like, keep_threads, store_tables  # noqa: F401 (keep_threads: autouse)
from test_resume import SET

import hemosph
import hemosph.io.store as store_mod
from hemosph.app import cli

T_END = 0.01  # 160 steps of dt = 6.25e-5 s, a checkpoint every 32 steps: about 36 commits
ARGS = ["duct", *[a for k, v in SET.items() for a in ("--set", f"{k}={v}")], "--t-end", str(T_END), "--no-progress"]
CHILD = Path(__file__).with_name("kill_child.py")
N_STEPS = round(T_END / 6.25e-5)
pytestmark = pytest.mark.filterwarnings("ignore:.*taking over a stale writer lock")  # after each SIGKILL
RC = {"KILL": -signal.SIGKILL, "TERM": 143, "INT": 130}  # the CLI's exit codes for SIGTERM and SIGINT


def _kind(path: Path) -> str:
    """What a commit wrote: scene.toml, manifest, geometry, checkpoint or the table of a part."""
    if path.name == "manifest.json":
        return "manifest"
    if path.name in ("scene.toml", "geometry.json"):
        return path.stem
    return "checkpoint" if path.parent.name == "checkpoints" else path.parent.name


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run (its tables, canonical order) and the kinds of its store's commits, in order."""
    out = tmp_path_factory.mktemp("kill-resume") / "reference"
    log, commit = [], store_mod._commit_tmp

    def counted(tmp, path):
        commit(tmp, path)
        log.append(_kind(Path(path)))

    store_mod._commit_tmp = counted
    try:
        hemosph.simulate(hemosph.load_scene("duct", SET), out=out, t_end=T_END, progress=False)
    finally:
        store_mod._commit_tmp = commit
    return store_tables(hemosph.open_store(out)), log


def _point(log, kind, k=1, after=None):
    """The 1-based index of the k-th commit of ``kind`` (k = -1: the last) whose predecessor is ``after``."""
    hits = [i + 1 for i, c in enumerate(log) if c == kind and (after is None or (i and log[i - 1] == after))]
    assert len(hits) >= abs(k), f"the reference run has {len(hits)} commits of {kind} after {after}: {log}"
    return hits[k - 1 if k > 0 else k]


def _check_stopped(run: Path, ref: dict):
    """The stopped store, where it has a manifest: opens, no row twice, every row the reference's."""
    if not (run / "manifest.json").exists():
        return
    st = hemosph.open_store(run)
    last = st.manifest["last_committed_step"]
    if last is None:
        return
    tabs = store_tables(st)
    assert not tabs["samples"].duplicated(["id", "step"]).any(), "the stopped store holds a sample twice"
    assert not tabs["globals"].step.duplicated().any(), "the stopped store holds a globals row twice"
    for name in ("samples", "events", "frames", "globals"):
        want = ref[name][ref[name].step <= last].reset_index(drop=True)
        got = tabs[name]
        if name == "globals":  # columns a part written before the first ledger row lacks read as missing
            want = want[got.columns]
        pd.testing.assert_frame_equal(got, want, check_exact=True, check_categorical=False, obj=f"stopped {name}")


def _trial(tmp_path, ref, sig, where, n, capsys):
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, str(CHILD), sig, where, str(n), "--", "run", *ARGS, "--out", str(run)],
                       capture_output=True, text=True, timeout=600)
    what = f"SIG{sig} at {where} {n}"
    assert r.returncode == RC[sig], f"{what}: rc {r.returncode}, not the stop asked for:\n{r.stdout}\n{r.stderr}"
    if sig != "KILL" and (run / "manifest.json").exists():
        assert hemosph.open_store(run).status in ("interrupted", "finished"), what
    _check_stopped(run, ref)
    capsys.readouterr()
    assert cli.main(["run", *ARGS, "--out", str(run), "--resume", "--start-if-missing"]) == 0, capsys.readouterr()
    assert_finished_like(hemosph.open_store(run), ref, f"resumed after SIG{sig} at {where} {n}")


# (signal, commit or precommit, kind, k, the kind committed just before): each a distinct state of the store
COMMIT_POINTS = [
    ("KILL", "commit", "scene", 1, None),                    # scene.toml only: no manifest yet
    ("KILL", "commit", "manifest", 1, None),                 # an empty store
    ("KILL", "commit", "geometry", 1, None),                 # geometry.json not yet listed
    ("KILL", "commit", "frames", 1, None),                   # the first parts renamed, none listed
    ("KILL", "commit", "events", 1, None),
    ("KILL", "commit", "manifest", 2, "samples"),            # a flush listed, its checkpoint not yet written
    ("KILL", "precommit", "checkpoint", 2, None),            # a checkpoint's temp file, not renamed
    ("KILL", "commit", "checkpoint", 2, None),               # a checkpoint renamed, not yet listed
    ("KILL", "commit", "manifest", 2, "checkpoint"),         # listed; the older checkpoints not yet deleted
    ("KILL", "commit", "particles", -1, None),               # the end: the particles table renamed
    ("KILL", "commit", "manifest", -1, None),                # closed "finished", the process not yet out
    ("TERM", "precommit", "manifest", 2, "samples"),         # SystemExit with the flush's parts renamed, unlisted
    ("TERM", "commit", "checkpoint", 2, None),
    ("TERM", "commit", "manifest", -1, None),                # inside close(): the store says finished
]


@pytest.mark.parametrize("sig, where, kind, k, after", COMMIT_POINTS,
                         ids=[f"SIG{s}-{w}-{kd}{k}" + (f"-after-{a}" if a else "") for s, w, kd, k, a in COMMIT_POINTS])
def test_stop_at_a_commit_point_then_resume(tmp_path, reference, capsys, sig, where, kind, k, after):
    ref, log = reference
    _trial(tmp_path, ref, sig, where, _point(log, kind, k, after), capsys)


@pytest.mark.parametrize("sig", ["TERM", "INT"])
def test_stop_by_signal_at_a_random_step_then_resume(tmp_path, reference, capsys, sig):
    """SIGTERM (the CLI closes the store as interrupted, exit 143) and SIGINT (KeyboardInterrupt, exit 130)
    right after a step drawn at random (named in a failure's message)."""
    _trial(tmp_path, reference[0], sig, "step", random.randint(1, N_STEPS - 1), capsys)


@pytest.mark.parametrize("sig", ["TERM", "INT"])
def test_duplicate_rows_after_a_signal_between_manifest_and_buffers(tmp_path, reference, capsys, sig):
    """Regression: a SystemExit (the CLI's SIGTERM handler) or KeyboardInterrupt raised after a flush's manifest
    was on disk but before the Recorder emptied its buffers made close() commit those rows again (parts
    ``...-001.parquet``): the interrupted store read every row of that flush twice.  Then resumed."""
    ref, log = reference
    _trial(tmp_path, ref, sig, "commit", _point(log, "manifest", 2, "samples"), capsys)


@pytest.mark.parametrize("sig", ["TERM", "INT"])
def test_events_of_the_steps_done_are_kept_after_a_signal_between_outputs(tmp_path, reference, capsys, sig):
    """Regression: a run stopped between two outputs closed its store with the samples and frames of its last
    steps but without the events of those steps (the solver hands its events over at each globals row and
    checkpoint), so the stopped store lacked rows the uninterrupted run has at the same steps (found by the
    random-step trial, intermittently).  A step with events after the last globals row before it, every time."""
    ref, _ = reference
    g = ref["globals"].step.to_numpy()
    ev = ref["events"].step.to_numpy()

    samples = set(ref["samples"].step)

    def lost(s):  # a sample row at step s, after the last globals row before it, with events between the two
        last_g = g[g <= s].max()
        return s not in g and s in samples and ((ev > last_g) & (ev <= s)).any()

    s = next(s for s in range(1, N_STEPS - 1) if lost(s))
    _trial(tmp_path, ref, sig, "step", s + 1, capsys)  # stopped after step s + 1: the sample at s is recorded
