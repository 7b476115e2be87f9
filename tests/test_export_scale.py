"""Exports that scale (issue 24): the CF trajectory file is a CF-1.11 contiguous ragged array (rowSize,
sample_dimension, int64 trajectory ids, time in seconds since an epoch), netCDF4 with zlib and chunks; its values
are the store's samples; the VTK export's filters select what they say; refusals exit 2 naming the option; both
read the samples part by part in bounded batches and buckets, never through a whole-table reader.

Small synthetic stores (hemosph.app.testing): a rotating cavity (every particle sampled, many parts and row
groups) and the duct (particles created, entering and leaving: cohorts, trajectories of different lengths).
"""

import argparse
import json
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from hemosph.app.testing import write_synthetic_store
from hemosph.io import export_ragged as rg
from hemosph.io.export import add_cli, write_trajectories, write_vtk
from hemosph.io.store import Recorder, Store, open_store

netCDF4 = pytest.importorskip("netCDF4", reason="the CF export needs netCDF4 (pip install 'hemosph[xarray]')")

SAMPLE_COLS = ["step", "t", "x", "y", "u", "v", "p", "rho", "age", "tau", "omega", "sacc", "dose", "t_above_1",
               "t_above_2"]


@pytest.fixture(scope="module")
def cavity(tmp_path_factory):
    """60 particles x 50 samples, a part every 7 samples, row groups of 100 rows: 8 parts, 30 row groups."""
    path = tmp_path_factory.mktemp("scale") / "cav"
    write_synthetic_store(path, "cavity", n_particles=60, n_samples=50, flush_every=7, row_group_rows=100)
    return open_store(path)


@pytest.fixture(scope="module")
def duct(tmp_path_factory):
    return open_store(write_synthetic_store(tmp_path_factory.mktemp("scale") / "duct", "duct", n_samples=40,
                                            flush_every=9))


def reference(store):
    """Every samples part read whole with pandas, sorted by (id, step): the truth to compare with."""
    df = pd.concat([pd.read_parquet(p) for p in store.part_paths("samples")], ignore_index=True)
    return df.sort_values(["id", "step"], ignore_index=True)


def export(*args):
    p = argparse.ArgumentParser(prog="hemosph")
    add_cli(p.add_subparsers(dest="cmd", required=True))
    a = p.parse_args(["export", *args])
    return a.func(a)


# ------------------------------------------------------------------------------------------ CF structure
def test_cf_file_is_a_contiguous_ragged_trajectory_file(cavity, tmp_path):
    f = write_trajectories(cavity, tmp_path / "t.nc", bucket_rows=500, batch_rows=64)
    ref = reference(cavity)
    with netCDF4.Dataset(f.path) as ds:
        assert ds.data_model == "NETCDF4"
        assert ds.featureType == "trajectory" and ds.Conventions == "CF-1.11"
        assert set(ds.dimensions) == {"trajectory", "obs"}
        assert len(ds.dimensions["obs"]) == len(ref) == f.n_obs
        assert len(ds.dimensions["trajectory"]) == ref["id"].nunique() == f.n_trajectories
        traj, rs = ds["trajectory"], ds["rowSize"]
        assert traj.dtype == np.int64 and traj.cf_role == "trajectory_id" and traj.dimensions == ("trajectory",)
        assert rs.sample_dimension == "obs" and rs.dimensions == ("trajectory",)
        assert int(rs[:].sum()) == len(ds.dimensions["obs"])
        time = ds["time"]
        assert time.dimensions == ("obs",) and time.units.startswith("seconds since ")
        assert time.units == f"seconds since {f.epoch}" and time.standard_name == "time" and time.axis == "T"
        assert time.calendar == "standard" and f.epoch in ds.time_epoch
        assert ds["x"].units == "m" and ds["x"].axis == "X" and ds["tau"].units == "Pa"
        assert ds["tau"].long_name == "scalar shear stress mu sqrt(2 D':D') (D' the traceless strain rate)"
        assert ds["tau"].coordinates == "time x y"
        assert ds["step"].dtype == np.int64
        for name in ("time", "x", "tau", "trajectory"):
            assert ds[name].filters()["zlib"] and ds[name].chunking() != "contiguous", name
        assert ds["time"].chunking()[0] <= 131_072


def test_cf_epoch_is_the_runs_start_from_the_manifest(cavity, tmp_path):
    created = pd.Timestamp(cavity.manifest["created"]).tz_convert("UTC").tz_localize(None)
    f = write_trajectories(cavity, tmp_path / "t.nc")
    assert pd.Timestamp(f.epoch) == created


def test_cf_epoch_falls_back_on_1970_when_the_manifest_has_no_time(cavity, tmp_path):
    run = tmp_path / "copy"
    import shutil

    shutil.copytree(cavity.path, run)
    m = json.loads((run / "manifest.json").read_text())
    m["created"] = "not a time"
    (run / "manifest.json").write_text(json.dumps(m))
    f = write_trajectories(Store(run), tmp_path / "t.nc")
    assert f.epoch == "1970-01-01 00:00:00"
    with netCDF4.Dataset(f.path) as ds:
        assert ds["time"].units == "seconds since 1970-01-01 00:00:00" and "1970-01-01" in ds.time_epoch


@pytest.mark.parametrize("bucket_rows", [100, 10**9])  # many buckets through temp files, one in memory
def test_cf_values_round_trip_against_store_samples(cavity, tmp_path, bucket_rows):
    xr = pytest.importorskip("xarray")
    f = write_trajectories(cavity, tmp_path / "t.nc", bucket_rows=bucket_rows, batch_rows=50)
    ref = reference(cavity)
    ids, counts = np.unique(ref["id"], return_counts=True)
    with xr.open_dataset(f.path, decode_times=False) as ds:
        np.testing.assert_array_equal(ds["trajectory"].values, ids)
        np.testing.assert_array_equal(ds["rowSize"].values, counts)
        for col in SAMPLE_COLS:
            np.testing.assert_array_equal(ds["time" if col == "t" else col].values, ref[col].to_numpy(), col)
        parts = cavity.particles().set_index("id").loc[ids]
        np.testing.assert_array_equal(ds["final_age"].values, parts["final_age"].to_numpy())
        assert ds["origin"].values.tolist() == parts["origin"].astype(str).tolist()
    with xr.open_dataset(f.path) as ds:  # CF decoding: the time axis as dates, epoch + t
        expect = pd.Timestamp(f.epoch) + pd.to_timedelta(ref["t"].to_numpy(), unit="s")
        got = pd.DatetimeIndex(ds["time"].values)
        # float seconds decode to whole nanoseconds: at most 1 ns apart
        assert np.abs((got - expect).asi8).max() <= 1
    # no temp file or bucket folder is left beside the output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.nc"]


def test_cf_ids_beyond_int32_stay_int64(tmp_path):
    """Regression (issue 24): the CF export narrowed ids to int32."""
    run = tmp_path / "big-ids"
    ids = np.array([2**40 + 7, 2**33, 5], dtype=np.int64)
    with Recorder(run, 'name = "box"\n') as rec:
        for s in range(3):
            rec.add_rows("samples", {"id": ids, "step": np.full(3, s, np.int64), "t": np.full(3, 0.1 * s),
                                     "x": np.arange(3.0) + s, "y": np.zeros(3)})
    f = write_trajectories(open_store(run), tmp_path / "t.nc")
    with netCDF4.Dataset(f.path) as ds:
        assert ds["trajectory"].dtype == np.int64
        np.testing.assert_array_equal(ds["trajectory"][:], np.sort(ids))
        np.testing.assert_array_equal(ds["rowSize"][:], [3, 3, 3])
        np.testing.assert_array_equal(ds["x"][:], [2, 3, 4, 1, 2, 3, 0, 1, 2])  # id 5 (x=2+s) first, then 2**33


def test_cf_time_units_are_not_bare_seconds(cavity, tmp_path):
    """Regression (issue 24): the CF export wrote time in "s", not valid CF for a time coordinate."""
    f = write_trajectories(cavity, tmp_path / "t.nc")
    with netCDF4.Dataset(f.path) as ds:
        assert ds["time"].units != "s" and " since " in ds["time"].units


# ------------------------------------------------------------------------------------------------ filters
def test_cf_filters_select_what_they_say(duct, tmp_path):
    xr = pytest.importorskip("xarray")
    ref = reference(duct)
    t0, t1 = 0.03, 0.07
    f = write_trajectories(duct, tmp_path / "w.nc", t0=t0, t1=t1, bucket_rows=200, batch_rows=64)
    want = ref[(ref["t"] >= t0) & (ref["t"] <= t1)].reset_index(drop=True)
    with xr.open_dataset(f.path, decode_times=False) as ds:
        np.testing.assert_array_equal(ds["time"].values, want["t"])
        np.testing.assert_array_equal(ds["tau"].values, want["tau"])
        np.testing.assert_array_equal(ds["trajectory"].values, np.unique(want["id"]))
        assert ds.hemosph_selection == "t in [0.03, 0.07] s"
    parts = duct.particles()
    inlet = set(parts.loc[parts["origin"] == "inlet", "id"]) & set(ref["id"])
    assert inlet and len(inlet) < ref["id"].nunique()
    f = write_trajectories(duct, tmp_path / "c.nc", cohort="inlet", fields="tau,origin")
    with xr.open_dataset(f.path, decode_times=False) as ds:
        assert set(ds["trajectory"].values.tolist()) == inlet and set(ds["origin"].values) == {"inlet"}
        assert set(ds.variables) == {"trajectory", "rowSize", "time", "x", "y", "step", "tau", "origin"}
    some = sorted(ref["id"].unique())[5:8]
    f = write_trajectories(duct, tmp_path / "i.nc", ids=",".join(map(str, some)))
    with xr.open_dataset(f.path, decode_times=False) as ds:
        np.testing.assert_array_equal(ds["trajectory"].values, some)
        np.testing.assert_array_equal(ds["x"].values, ref.loc[ref["id"].isin(some), "x"])


def _frame_ids(out, pv):
    root = ET.parse(out / "frames.pvd").getroot()
    return [(float(e.get("timestep")), pv.read(out / e.get("file"))) for e in root.iter("DataSet")]


def test_vtk_filters_select_what_they_say(duct, tmp_path):
    pv = pytest.importorskip("pyvista")
    ref = reference(duct)
    frames = duct.frames()
    t0, t1 = float(frames["t"].iloc[1]), float(frames["t"].iloc[2])
    fluid = [set(f.loc[f["kind"].astype(str) == "fluid", "id"]) for f in (duct.frame(s) for s in frames["step"])]
    some = sorted(fluid[1] & fluid[2])[3:9]  # fluid particles in both frames of the window
    some += [int(min(fluid[0] - fluid[1] - fluid[2]))]  # and one gone by then: in neither frame
    w = write_vtk(duct, tmp_path / "v", t0=t0, t1=t1, ids=some, kinds="fluid", fields="tau,u,velocity")
    got = _frame_ids(w.out, pv)
    assert [t for t, _ in got] == [t0, t1] and w.n_frames == 2
    for t, mesh in got:
        step = int(frames.loc[frames["t"] == t, "step"].iloc[0])
        df = duct.frame(step)
        df = df[df["id"].isin(some) & (df["kind"].astype(str) == "fluid")]
        np.testing.assert_array_equal(mesh.point_data["id"], df["id"])
        assert set(mesh.point_data) == {"id", "u", "velocity"}  # tau is no frame column; no kind: not asked
    lines = pv.read(w.pathlines)
    want = ref[ref["id"].isin(some) & (ref["t"] >= t0) & (ref["t"] <= t1)]
    assert lines.n_lines == want["id"].nunique() and lines.n_points == len(want)
    assert set(lines.point_data) == {"id", "tau", "u"}
    np.testing.assert_array_equal(lines.point_data["tau"], want["tau"])
    np.testing.assert_array_equal(lines.cell_data["id"], np.unique(want["id"]))
    assert set(lines.cell_data) == {"id"}  # particles-table columns not asked for


def test_vtk_kinds_keep_only_those_particles_in_frames(duct, tmp_path):
    pv = pytest.importorskip("pyvista")
    w = write_vtk(duct, tmp_path / "v", kinds="wall,inlet")
    from hemosph.config.kinds import KIND_NAMES

    for _, mesh in _frame_ids(w.out, pv):
        kinds = set(np.asarray(KIND_NAMES)[mesh.point_data["kind"]])
        assert kinds and kinds <= {"wall", "inlet"} and "wall" in kinds


def test_vtk_pathlines_in_pieces_equal_one_file(cavity, tmp_path):
    pv = pytest.importorskip("pyvista")
    one = write_vtk(cavity, tmp_path / "one")
    many = write_vtk(cavity, tmp_path / "many", bucket_rows=700, batch_rows=64)
    assert one.pathlines.name == "pathlines.vtp" and one.n_pieces == 1
    assert many.pathlines.name == "pathlines.vtm" and many.n_pieces == 5  # 60 x 50 samples, 14 trajectories a piece
    single = pv.read(one.pathlines)
    blocks = pv.read(many.pathlines)
    assert len(blocks) == many.n_pieces
    for name in ("id", "t", "tau", "x"):
        np.testing.assert_array_equal(np.concatenate([b.point_data[name] for b in blocks]), single.point_data[name])
    np.testing.assert_array_equal(np.concatenate([b.cell_data["id"] for b in blocks]), single.cell_data["id"])
    np.testing.assert_array_equal(np.concatenate([b.cell_data["final_age"] for b in blocks]),
                                  single.cell_data["final_age"])
    assert sum(b.n_lines for b in blocks) == single.n_lines == 60
    assert not any(p.name.startswith(".hemosph-export-") for p in (tmp_path / "many").iterdir())


# ----------------------------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("cmd", ["xarray", "vtk"])
def test_an_empty_selection_refuses_and_writes_nothing(cavity, tmp_path, capsys, cmd):
    out = tmp_path / ("t.nc" if cmd == "xarray" else "v")
    assert export(cmd, str(cavity.path), "--t0", "100", "--out", str(out), "--no-progress") == 2
    assert "nothing to export" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("cmd", ["xarray", "vtk"])
@pytest.mark.parametrize("args, option", [(["--fields", "tau,speed"], "--fields"), (["--cohort", "left"], "--cohort"),
                                          (["--ids", "1,x"], "--ids"), (["--t0", "1", "--t1", "0.5"], "--t1")])
def test_unknown_option_values_refuse_naming_the_option(cavity, tmp_path, capsys, cmd, args, option):
    out = tmp_path / ("t.nc" if cmd == "xarray" else "v")
    assert export(cmd, str(cavity.path), *args, "--out", str(out), "--no-progress") == 2
    err = capsys.readouterr().err
    assert option in err and "hemosph: error:" in err
    assert list(tmp_path.iterdir()) == []


def test_unknown_kind_refuses_naming_the_option(cavity, tmp_path, capsys):
    assert export("vtk", str(cavity.path), "--kinds", "fluid,blood", "--out", str(tmp_path / "v")) == 2
    err = capsys.readouterr().err
    assert "--kinds blood" in err and "fluid, wall" in err and not (tmp_path / "v").exists()


def test_missing_netcdf4_names_the_extra(cavity, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "netCDF4", None)  # import netCDF4 -> ImportError
    assert export("xarray", str(cavity.path), "--out", str(tmp_path / "t.nc")) == 2
    assert "hemosph[xarray]" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_cf_alias_and_progress(cavity, tmp_path, capsys):
    assert export("cf", str(cavity.path), "--out", str(tmp_path / "a.nc")) == 0
    cap = capsys.readouterr()
    assert "contiguous ragged" in cap.out and "write" in cap.err and "rows" in cap.err  # the tqdm bars
    assert export("xarray", str(cavity.path), "--out", str(tmp_path / "b.nc"), "--no-progress") == 0
    assert capsys.readouterr().err == ""


# -------------------------------------------------------------------------------------------- bounded reads
def _spy(monkeypatch, store):
    """Forbid every whole-table read of the samples and record what part_batches and the buckets hand on."""
    seen = {"batches": [], "buckets": []}

    def forbidden(*a, **k):
        raise AssertionError("an export read the samples through a whole-table reader")

    for name in ("samples", "history", "dataset", "table"):
        monkeypatch.setattr(Store, name, forbidden if name != "table" else _only_small_tables(Store.table))
    read_table = pq.read_table

    def guarded_read_table(source, *a, **k):
        if "samples" in str(source):
            forbidden()
        return read_table(source, *a, **k)

    monkeypatch.setattr(pq, "read_table", guarded_read_table)
    part_batches, emit = rg.part_batches, rg._emit

    def spy_batches(st, path, columns, filter=None, batch_rows=rg.BATCH_ROWS, schema=None):
        for b in part_batches(st, path, columns, filter, batch_rows, schema):
            seen["batches"].append((path, b.num_rows))
            yield b

    def spy_emit(k, bound, p, tbl):
        seen["buckets"].append(0 if tbl is None else tbl.num_rows)
        return emit(k, bound, p, tbl)

    monkeypatch.setattr(rg, "part_batches", spy_batches)
    monkeypatch.setattr(rg, "_emit", spy_emit)
    return seen


def _only_small_tables(table):
    def guarded(self, name):
        if name == "samples":
            raise AssertionError("an export read the samples table whole")
        return table(self, name)
    return guarded


@pytest.mark.parametrize("what", ["cf", "vtk"])
def test_exports_read_the_store_part_by_part_in_bounded_batches(cavity, tmp_path, monkeypatch, what):
    pytest.importorskip("pyvista")
    n = len(reference(cavity))  # before the spy's guard bites: the truth read whole
    seen = _spy(monkeypatch, cavity)
    parts = cavity.part_paths("samples")
    if what == "cf":
        write_trajectories(cavity, tmp_path / "t.nc", bucket_rows=400, batch_rows=40)
    else:
        write_vtk(cavity, tmp_path / "v", bucket_rows=400, batch_rows=40)
    assert len(parts) == 8
    # every part read, in its own batches of at most batch_rows rows; every row twice (count, distribute)
    assert {p for p, _ in seen["batches"]} == set(parts)
    assert max(r for _, r in seen["batches"]) <= 40
    assert sum(r for _, r in seen["batches"]) == 2 * n
    # the writer got the samples in buckets of at most bucket_rows rows (trajectories of 50: 8 a bucket)
    assert seen["buckets"] and max(seen["buckets"]) <= 400 and sum(seen["buckets"]) == n
    assert len(seen["buckets"]) == 8


def test_numpy_memory_of_the_cf_export_stays_a_bucket_not_the_store(tmp_path):
    """tracemalloc sees numpy's allocations: the export's peak stays near one bucket's columns, far below the
    samples' size (a version holding every sample as float64 columns would need the store's whole size)."""
    import tracemalloc

    run = write_synthetic_store(tmp_path / "cav", "cavity", n_particles=500, n_samples=120, flush_every=10)
    st = open_store(run)
    n = st.info()["samples"]["rows"]
    whole = n * len(SAMPLE_COLS) * 8  # the samples as float64 columns
    tracemalloc.start()
    try:
        write_trajectories(st, tmp_path / "t.nc", bucket_rows=4000, batch_rows=2000)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert n == 60_000
    assert peak < whole / 5, (peak, whole)


def test_buckets_grow_rather_than_open_more_files_than_the_cap(cavity, tmp_path, monkeypatch):
    xr = pytest.importorskip("xarray")
    monkeypatch.setattr(rg, "max_buckets", lambda: 3)
    sizes = []
    emit = rg._emit
    monkeypatch.setattr(rg, "_emit", lambda k, bound, p, tbl: sizes.append(tbl.num_rows) or emit(k, bound, p, tbl))
    f = write_trajectories(cavity, tmp_path / "t.nc", bucket_rows=100, batch_rows=64)
    assert len(sizes) == 3 and sum(sizes) == 3000 and max(sizes) <= 1000  # 60 x 50 samples in 3 buckets
    with xr.open_dataset(f.path, decode_times=False) as ds:
        np.testing.assert_array_equal(ds["tau"].values, reference(cavity)["tau"])


def test_complevel_zero_writes_uncompressed_and_the_same_values(cavity, tmp_path):
    assert export("xarray", str(cavity.path), "--out", str(tmp_path / "z.nc"), "--complevel", "0",
                  "--no-progress") == 0
    assert export("xarray", str(cavity.path), "--out", str(tmp_path / "c.nc"), "--no-progress") == 0
    with netCDF4.Dataset(tmp_path / "z.nc") as z, netCDF4.Dataset(tmp_path / "c.nc") as c:
        assert not z["tau"].filters()["zlib"] and c["tau"].filters()["zlib"]
        np.testing.assert_array_equal(z["tau"][:], c["tau"][:])
    assert (tmp_path / "z.nc").stat().st_size > (tmp_path / "c.nc").stat().st_size
