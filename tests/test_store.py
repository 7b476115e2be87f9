"""Tests for hemosph.io.store: round trip, atomicity, resume, checkpoints, failure status, long tables."""

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from hemosph.io.store import (
    SCHEMA_VERSION,
    NoSamples,
    NotTracked,
    OutOfRange,
    Recorder,
    Store,
    open_store,
    read_checkpoint,
)
from hemosph.setup.particles import KIND_NAMES

SCENE = 'name = "box"\n[fluid]\nrho0 = 1060.0\n'
N = 20


def frame_cols(step, n=N, seed=0):
    """A snapshot with ids in shuffled order (the store must sort them)."""
    rng = np.random.default_rng(seed + step)
    ids = rng.permutation(n).astype(np.int64) + 100
    cols = {"id": ids, "kind": (ids % len(KIND_NAMES)).astype(np.int8)}
    for name in ("x", "y", "u", "v", "rho", "p", "m", "vort"):
        cols[name] = rng.standard_normal(n)
    return cols


def record(path, steps=(0, 10, 20), dt=1e-3, **kw):
    """Frames at ``steps`` (flush after the second), one globals row per frame; returns what was given."""
    given = {}
    with Recorder(path, SCENE, meta={"case": "box"}, **kw) as rec:
        for i, s in enumerate(steps):
            given[s] = frame_cols(s)
            rec.add_frame(s, s * dt, given[s])
            rec.add_globals({"step": s, "t": s * dt, "dt": dt, "ekin": np.float64(0.5 * s)})
            if i == 1:
                rec.flush()
    return given


def expected_frame(cols, step, t):
    df = pd.DataFrame(cols)
    df["kind"] = [KIND_NAMES[k] for k in df["kind"]]
    df["step"], df["t"] = step, t
    return df.sort_values("id", ignore_index=True)


def test_round_trip(tmp_path):
    run = tmp_path / "run"
    given = record(run)
    st = open_store(run)
    assert st.status == "finished" and st.scene_text == SCENE
    assert st.manifest["schema_version"] == SCHEMA_VERSION and st.manifest["meta"] == {"case": "box"}
    assert st.manifest["last_committed_step"] == 20 and len(st.manifest["parts"]["frames"]) == 2
    assert st.manifest["units"]["p"] == "Pa"

    fr = st.frames()
    assert fr["step"].tolist() == [0, 10, 20]
    np.testing.assert_allclose(fr["t"], [0.0, 0.01, 0.02])

    snap = st.snapshot(0.012)  # nearest frame is step 10
    assert snap["id"].is_monotonic_increasing and (snap["step"] == 10).all()
    assert list(snap.columns) == [*given[10], "step", "t"]
    exp = expected_frame(given[10], 10, 0.01)
    assert snap["kind"].astype(str).tolist() == exp["kind"].tolist()
    assert set(snap["kind"].cat.categories) == set(KIND_NAMES)
    num = [c for c in exp.columns if c != "kind"]
    pd.testing.assert_frame_equal(snap[num], exp[num], check_dtype=False)
    assert snap["id"].dtype == np.int64 and snap["x"].dtype == np.float64
    assert (st.snapshot(1.0, nearest=True)["step"] == 20).all()
    with pytest.raises(OutOfRange, match=r"t in \[0, 0.02\] s .* nearest=True"):
        st.snapshot(1.0)

    glob = st.globals()
    assert glob["step"].tolist() == [0, 10, 20]
    np.testing.assert_allclose(glob["ekin"], [0.0, 5.0, 10.0])
    np.testing.assert_allclose(glob["dt"], 1e-3)


def test_auto_flush(tmp_path):
    with Recorder(tmp_path / "run", SCENE, flush_rows=30) as rec:
        rec.add_frame(0, 0.0, frame_cols(0))
        assert rec.manifest["parts"] == {}
        rec.add_frame(1, 0.1, frame_cols(1))  # 40 rows buffered > 30
        assert rec.manifest["parts"]["frames"] == ["part-0000000000-0000000001.parquet"]
    assert Store(tmp_path / "run").frames()["step"].tolist() == [0, 1]


def test_atomicity_ignores_orphans_and_temp_files(tmp_path):
    run = tmp_path / "run"
    record(run)
    hidden = [p for p in run.rglob(".*") if p.is_file()]
    assert hidden == []
    listed = Store(run).manifest["parts"]["frames"]
    # a crash after a part rename but before the manifest write leaves an unlisted part behind
    shutil.copy(run / "frames" / listed[-1], run / "frames" / "part-0000000020-0000000030.parquet")
    shutil.copy(run / "frames" / listed[0], run / "frames" / ".part-0000000040-0000000040.parquet.tmp")
    (run / ".manifest.json.tmp").write_text("{not json")
    st = Store(run)
    assert st.frames()["step"].tolist() == [0, 10, 20]
    assert len(st.table("frames")) == 3 * N
    assert len(st.snapshot(0.02)) == N


def test_existing_store_needs_resume(tmp_path):
    run = tmp_path / "run"
    record(run, steps=(0, 10))
    with pytest.raises(FileExistsError, match="already holds a store"):
        Recorder(run, SCENE)
    with Recorder(run, SCENE, resume=True) as rec:
        assert rec.manifest["status"] == "running"
        with pytest.raises(ValueError, match="after the last frame"):
            rec.add_frame(10, 0.01, frame_cols(10))
        rec.add_frame(30, 0.03, frame_cols(30))
    st = Store(run)
    assert st.frames()["step"].tolist() == [0, 10, 30]
    assert (st.snapshot(0.0)["step"] == 0).all() and (st.snapshot(0.03)["step"] == 30).all()
    with pytest.raises(FileNotFoundError):
        Recorder(tmp_path / "other", SCENE, resume=True)


def test_checkpoints_round_trip_and_pruning(tmp_path):
    run = tmp_path / "run"
    assert read_checkpoint(run) is None
    with Recorder(run, SCENE) as rec:
        for s in (5, 10, 15):
            rec.add_frame(s, s * 0.1, frame_cols(s))
            arrays = {"x": np.arange(4.0) + s, "id": np.arange(4, dtype=np.int64)}
            path = rec.write_checkpoint(s, s * 0.1, arrays, {"next_id": 4 + s, "dt": 1e-3})
            assert path.name == f"ckpt-{s:010d}.npz"
            # the checkpoint is aligned with part boundaries: everything before it is committed
            assert rec.manifest["frames"][-1][0] == s and rec.manifest["last_checkpoint"] == path.name
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "ckpt-0000000010.npz",
        "ckpt-0000000015.npz",
    ]
    step, t, arrays, state = read_checkpoint(run)
    assert (step, t, state) == (15, 1.5, {"next_id": 19, "dt": 1e-3})
    np.testing.assert_array_equal(arrays["x"], np.arange(4.0) + 15)
    assert arrays["id"].dtype == np.int64


def test_resume_and_rewind_to_checkpoint(tmp_path):
    run = tmp_path / "run"
    with Recorder(run, SCENE) as rec:
        for s in (0, 1, 2, 3):
            rec.add_frame(s, float(s), frame_cols(s))
            rec.add_globals({"step": s, "t": float(s)})
            if s == 1:
                rec.write_checkpoint(s, float(s), {"x": np.zeros(2)}, {})
    step, t, _, _ = read_checkpoint(run)
    with Recorder(run, SCENE, resume=True) as rec:
        rec.rewind(step)
        for s in (2, 3):
            rec.add_frame(s, float(s), frame_cols(s, seed=7))
            rec.add_globals({"step": s, "t": float(s)})
    st = Store(run)
    assert st.frames()["step"].tolist() == [0, 1, 2, 3]
    assert st.globals()["step"].tolist() == [0, 1, 2, 3]
    snap = st.snapshot(3.0)
    exp = expected_frame(frame_cols(3, seed=7), 3, 3.0)
    np.testing.assert_allclose(snap["x"], exp["x"])


def test_context_manager_marks_failure(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(RuntimeError, match="blew up"):
        with Recorder(run, SCENE) as rec:
            rec.add_frame(0, 0.0, frame_cols(0))
            raise RuntimeError("solver blew up")
    st = Store(run)
    assert st.status == "failed" and st.manifest["message"] == "solver blew up"
    assert st.frames()["step"].tolist() == [0]  # buffered rows were still committed
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "failed"


def test_missing_store_and_empty_tables(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope"):
        Store(tmp_path / "nope")
    run = tmp_path / "run"
    with Recorder(run, SCENE):
        pass
    st = Store(run)
    with pytest.raises(NoSamples, match="has no samples"):
        st.history([1, 2])
    assert st.particles().empty and st.events().empty
    assert st.globals().empty and st.frames().empty
    with pytest.raises(ValueError, match="has no frames"):
        st.snapshot(0.0)


def test_samples_history(tmp_path):
    run = tmp_path / "run"
    ids = np.arange(5, dtype=np.int64)
    with Recorder(run, SCENE) as rec:
        for s in (3, 1, 2):  # out of order: the part is sorted by (id, step)
            rec.add_rows(
                "samples",
                {"id": ids, "step": np.full(5, s), "t": np.full(5, 0.1 * s), "x": ids + 10.0 * s},
            )
            if s == 1:
                rec.flush()
        rec.add_rows("events", {"step": np.array([2]), "id": np.array([4]), "kind": np.array(["exit"])})
        rec.add_rows("particles", {"id": ids, "kind": np.zeros(5, np.int8), "birth": np.zeros(5)})
    st = Store(run)
    h = st.history([1, 3])
    assert h.index.names == ["id", "t"]
    assert h.index.get_level_values("id").tolist() == [1, 1, 1, 3, 3, 3]
    assert h["step"].tolist() == [1, 2, 3] * 2
    np.testing.assert_allclose(h.loc[3]["x"], [13.0, 23.0, 33.0])
    with pytest.raises(NotTracked, match=r"no samples of id\(s\) 99: it tracked 5 particles, ids between 0 and 4"):
        st.history(99)
    assert st.history([3, 99]).index.get_level_values("id").unique().tolist() == [3]  # the tracked ones
    assert st.events()["kind"].tolist() == ["exit"]
    assert st.particles()["kind"].astype(str).tolist() == ["fluid"] * 5


def test_rewind_drops_named_tables_and_keeps_the_newest_earlier_checkpoint(tmp_path):
    run = tmp_path / "run"
    with Recorder(run, SCENE) as rec:
        for s in (0, 1, 2):
            rec.add_rows("samples", {"id": np.arange(3, dtype=np.int64), "step": np.full(3, s), "x": np.zeros(3)})
            rec.write_checkpoint(s, float(s), {"x": np.zeros(1)}, {})
        rec.add_rows("particles", {"id": np.arange(3, dtype=np.int64), "m": np.ones(3)})
    with Recorder(run, SCENE, resume=True) as rec:
        rec.rewind(1, drop=("particles",))
        assert rec.manifest["last_checkpoint"] == "ckpt-0000000001.npz"
        assert rec.manifest["parts"]["particles"] == [] and rec.manifest["last_committed_step"] == 1
    st = Store(run)
    assert sorted(st.samples().step.unique()) == [0, 1] and st.particles().empty
    with Recorder(tmp_path / "other", SCENE) as rec:
        rec.close(status="interrupted", message="interrupted at step 3")
    assert Store(tmp_path / "other").status == "interrupted"
