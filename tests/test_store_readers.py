"""Store readers: row-group-selective history, samples/dataset/part_paths, compact, exports (xarray, VTK),
other engines (DuckDB, Dask) over the parts, and the store/export CLI hooks."""

import argparse
import json
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from hemosph.app.testing import write_synthetic_store
from hemosph.io.export import add_cli, to_vtk, to_xarray, write_netcdf
from hemosph.io.store import (
    ROW_GROUP_ROWS,
    NotTracked,
    Recorder,
    Store,
    add_store_cli,
    compact,
    format_info,
    open_store,
)

RG = 300  # rows per row group in the test stores: several row groups per part


@pytest.fixture(scope="module")
def duct(tmp_path_factory):
    """Synthetic duct store: 3 samples parts (flush every 15 of 40 samples), row groups of RG rows."""
    path = tmp_path_factory.mktemp("readers") / "duct"
    write_synthetic_store(path, "duct", n_samples=40, flush_every=15, row_group_rows=RG)
    return open_store(path)


@pytest.fixture(scope="module")
def compacted(duct, tmp_path_factory):
    return open_store(compact(duct.path, tmp_path_factory.mktemp("compact") / "c", part_rows=2000,
                              row_group_rows=RG))


def full_samples(store):
    """Reference: every part read whole with pandas, sorted by (id, step)."""
    df = pd.concat([pd.read_parquet(p) for p in store.part_paths("samples")], ignore_index=True)
    return df.sort_values(["id", "step"], ignore_index=True)


def reference_history(store, ids):
    df = full_samples(store)
    return df[df["id"].isin(ids)].sort_values(["id", "step", "t"]).set_index(["id", "t"])


def groups_holding(store, i):
    """(part, row group) pairs whose id min/max statistics contain id i, from the footers directly."""
    out = []
    for path in store.part_paths("samples"):
        md = pq.read_metadata(path)
        j = md.schema.names.index("id")
        for g in range(md.num_row_groups):
            st = md.row_group(g).column(j).statistics
            if st.min <= i <= st.max:
                out.append((path.name, g))
    return out


# ------------------------------------------------------------------------------------------ history
def test_recorder_writes_bounded_row_groups(duct):
    assert Recorder.__init__.__kwdefaults__["row_group_rows"] == ROW_GROUP_ROWS == 65_536
    for path in duct.part_paths("samples"):
        md = pq.read_metadata(path)
        assert md.num_row_groups > 1
        assert max(md.row_group(g).num_rows for g in range(md.num_row_groups)) <= RG
        ids = pq.read_table(path, columns=["id", "step"]).to_pandas()
        assert ids.equals(ids.sort_values(["id", "step"], ignore_index=True))


def test_history_reads_only_row_groups_that_can_hold_the_ids(duct, monkeypatch):
    reads = []
    orig = pq.ParquetFile.read_row_groups

    def spy(self, row_groups, *a, **kw):
        reads.append(list(row_groups))
        return orig(self, row_groups, *a, **kw)

    def no_full_read(*a, **kw):
        raise AssertionError("history() must not read whole parts")

    ids_all = np.unique(full_samples(duct)["id"])
    total_groups = sum(pq.read_metadata(p).num_row_groups for p in duct.part_paths("samples"))
    monkeypatch.setattr(pq.ParquetFile, "read_row_groups", spy)
    monkeypatch.setattr(pq, "read_table", no_full_read)
    for i in (int(ids_all[0]), int(ids_all[len(ids_all) // 2]), int(ids_all[-1])):
        reads.clear()
        h = duct.history(i)
        expect = groups_holding(duct, i)
        info = duct.last_read
        assert info["row_groups"] == total_groups and info["parts"] == 3
        assert info["row_groups_read"] == len(expect) == sum(len(r) for r in reads)
        assert info["row_groups_read"] < total_groups / 3  # selective: about one group per part
        assert info["rows_read"] <= len(expect) * RG
        assert len(h) > 0 and (h.index.get_level_values("id") == i).all()
    monkeypatch.undo()
    for ids in ([int(ids_all[3])], [int(ids_all[1]), int(ids_all[-2]), 10**9]):
        pd.testing.assert_frame_equal(duct.history(ids), reference_history(duct, ids))
    with pytest.raises(NotTracked, match="no samples of id"):
        duct.history([10**9])
    assert duct.last_read["row_groups_read"] == 0
    assert duct.history([]).empty
    h = duct.history(int(ids_all[5]), columns=["age"])
    assert list(h.columns) == ["step", "age"]


def test_samples_dataset_part_paths(duct):
    paths = duct.part_paths("samples")
    assert len(paths) == 3 and all(p.is_file() and p.parent.name == "samples" for p in paths)
    assert [p.name for p in paths] == duct.manifest["parts"]["samples"]
    ref = full_samples(duct)
    got = duct.samples().sort_values(["id", "step"], ignore_index=True)
    pd.testing.assert_frame_equal(got, ref)
    sub = duct.samples(columns=["id", "t", "tau"], filters=[("tau", ">", 2.0), ("t", ">=", 0.1)])
    exp = ref[(ref["tau"] > 2.0) & (ref["t"] >= 0.1)][["id", "t", "tau"]]
    assert list(sub.columns) == ["id", "t", "tau"] and len(sub) == len(exp) > 0
    ds = duct.dataset("samples")
    assert ds.count_rows() == len(ref) and set(ds.schema.names) == set(ref.columns)
    assert duct.dataset("events").count_rows() == len(duct.events())
    assert duct.part_paths("nope") == [] and duct.dataset("nope").count_rows() == 0


def test_parts_with_different_columns_read_as_nulls(tmp_path):
    with Recorder(tmp_path / "run", "") as rec:
        rec.add_rows("samples", {"id": np.arange(3), "step": np.zeros(3, np.int64), "t": np.zeros(3)})
        rec.flush()
        rec.add_rows("samples", {"id": np.arange(3), "step": np.ones(3, np.int64), "t": np.ones(3),
                                 "tau": np.full(3, 2.0)})
    st = Store(tmp_path / "run")
    df = st.samples().sort_values(["id", "step"], ignore_index=True)
    assert df["tau"].isna().sum() == 3 and (df["tau"].dropna() == 2.0).all()
    h = st.history(1)
    assert h["step"].tolist() == [0, 1] and np.isnan(h["tau"].iloc[0])


# ------------------------------------------------------------------------------------------ compact
def test_compact_round_trip(duct, compacted, tmp_path):
    assert compacted.manifest["compacted"]["from"] == str(duct.path)
    for key in ("units", "meta", "frames", "last_committed_step", "status", "schema_version"):
        assert compacted.manifest[key] == duct.manifest[key]
    for table in ("frames", "globals", "events", "particles"):
        assert compacted.manifest["parts"][table] == duct.manifest["parts"][table]
        pd.testing.assert_frame_equal(compacted.table(table), duct.table(table))
    assert compacted.scene_text == duct.scene_text
    # samples: sorted by (id, step) across parts, disjoint id ranges, bounded parts, same rows
    ranges = []
    for path in compacted.part_paths("samples"):
        df = pd.read_parquet(path)
        assert len(df) <= 2000
        assert df.equals(df.sort_values(["id", "step"], ignore_index=True))
        ranges.append((df["id"].min(), df["id"].max()))
    assert len(ranges) > 1 and all(a[1] < b[0] for a, b in zip(ranges, ranges[1:]))
    pd.testing.assert_frame_equal(full_samples(compacted), full_samples(duct))
    ids = np.unique(full_samples(duct)["id"])
    for sel in ([int(ids[0])], [int(ids[7]), int(ids[200])], ids.tolist()):
        pd.testing.assert_frame_equal(compacted.history(sel), duct.history(sel))
    compacted.history(int(ids[100]))
    assert compacted.last_read["parts_read"] == 1 and compacted.last_read["row_groups_read"] <= 2
    with pytest.raises(FileExistsError):
        compact(duct.path, compacted.path)
    # default output: RUN-compact next to the run
    run = tmp_path / "small"
    write_synthetic_store(run, "cavity", n_particles=20, n_samples=5, flush_every=2)
    out = compact(run)
    assert out == tmp_path / "small-compact" and open_store(out).history([1003]).equals(Store(run).history([1003]))


# ------------------------------------------------------------------------------------------- xarray
def test_to_xarray(duct):
    pytest.importorskip("xarray", reason="to_xarray needs xarray (pip install 'hemosph[xarray]')")
    pytest.importorskip("netCDF4", reason="to_xarray writes through netCDF4 (pip install 'hemosph[xarray]')")
    ds = to_xarray(duct)
    ref = full_samples(duct)
    ids = np.unique(ref["id"])
    counts = ref.groupby("id").size()
    assert dict(ds.sizes) == {"trajectory": ids.size, "obs": len(ref)}  # contiguous ragged: obs = every sample
    assert ds.attrs["featureType"] == "trajectory" and ds.attrs["Conventions"] == "CF-1.11"
    assert ds["trajectory"].dims == ("trajectory",) and ds["trajectory"].attrs["cf_role"] == "trajectory_id"
    np.testing.assert_array_equal(ds["trajectory"].values, ids)
    for name in ("time", "x", "y", "tau", "age", "sacc", "dose", "t_above_1", "t_above_2", "omega", "p", "step"):
        assert ds[name].dims == ("obs",), name
    units = duct.manifest["units"]
    assert ds["x"].attrs["units"] == "m" and ds["time"].attrs["units"].startswith("seconds since ")
    assert ds["tau"].attrs["units"] == units["tau"] == "Pa" and ds["sacc"].attrs["units"] == "Pa s"
    assert ds["time"].attrs["standard_name"] == "time"
    np.testing.assert_array_equal(ds["rowSize"].values, counts.to_numpy())
    assert ds["rowSize"].attrs["sample_dimension"] == "obs"
    k = int(np.argmax(counts.to_numpy() < counts.max()))  # a trajectory shorter than the longest
    i = int(ids[k])
    h = duct.history(i).reset_index()
    start = int(counts.to_numpy()[:k].sum())
    one = slice(start, start + len(h))
    np.testing.assert_array_equal(ds["x"].values[one], h["x"])
    np.testing.assert_array_equal(ds["time"].values[one], h["t"])
    np.testing.assert_array_equal(ds["age"].values[one], h["age"])
    parts = duct.particles().set_index("id")
    assert ds["origin"].values[k] == parts.loc[i, "origin"]
    np.testing.assert_array_equal(ds["final_age"].values, parts.loc[ids, "final_age"].to_numpy())
    sub = to_xarray(duct, ids=[int(ids[3]), int(ids[1])])
    assert sub.sizes["trajectory"] == 2 and sub["trajectory"].values.tolist() == [int(ids[1]), int(ids[3])]


def test_to_xarray_netcdf_round_trip(duct, tmp_path):
    xr = pytest.importorskip("xarray", reason="to_xarray needs xarray (pip install 'hemosph[xarray]')")
    pytest.importorskip("netCDF4", reason="to_xarray writes through netCDF4 (pip install 'hemosph[xarray]')")
    ids = np.unique(full_samples(duct)["id"])[:30]
    ds = to_xarray(duct, ids=ids)
    path = write_netcdf(ds, tmp_path / "t.nc")
    with xr.open_dataset(path, decode_times=False) as back:
        assert back.attrs["featureType"] == "trajectory" and back["trajectory"].attrs["cf_role"] == "trajectory_id"
        np.testing.assert_array_equal(back["trajectory"].values, ids)
        np.testing.assert_array_equal(back["tau"].values, ds["tau"].values)
        assert back["tau"].attrs["units"] == "Pa"


# ---------------------------------------------------------------------------------------------- VTK
def test_to_vtk(duct, tmp_path):
    pv = pytest.importorskip("pyvista", reason="to_vtk needs pyvista")
    out = to_vtk(duct, tmp_path / "vtk")
    assert out == tmp_path / "vtk"
    frames = duct.frames()
    root = ET.parse(out / "frames.pvd").getroot()
    entries = root.find("Collection").findall("DataSet")
    assert len(entries) == len(frames) > 1
    for e, (step, t) in zip(entries, frames.itertuples(index=False)):
        assert float(e.get("timestep")) == t
        mesh = pv.read(out / e.get("file"))
        df = duct.frame(step)
        assert mesh.n_points == len(df) and mesh.n_verts == len(df)
        for name in ("u", "v", "rho", "p", "kind", "id"):
            assert name in mesh.point_data, name
        np.testing.assert_array_equal(mesh.point_data["id"], df["id"])
        np.testing.assert_allclose(mesh.points[:, 0], df["x"])
        kinds = np.asarray(mesh.field_data["kind_names"])[mesh.point_data["kind"]]
        assert kinds.tolist() == df["kind"].astype(str).tolist()
    lines = pv.read(out / "pathlines.vtp")
    ref = full_samples(duct)
    assert lines.n_points == len(ref) and lines.n_lines == ref["id"].nunique()
    for name in ("t", "tau", "age", "sacc", "dose", "t_above_1", "id"):
        np.testing.assert_array_equal(lines.point_data[name], ref[name])
    np.testing.assert_array_equal(lines.cell_data["id"], np.unique(ref["id"]))
    # the first polyline is the first particle's samples in step order
    first = lines.lines[1:1 + lines.lines[0]]
    assert (ref["id"].to_numpy()[first] == ref["id"].iloc[0]).all() and np.all(np.diff(first) == 1)


# ------------------------------------------------------------------------------------ other engines
def test_duckdb_over_parts_equals_pandas(duct):
    duckdb = pytest.importorskip("duckdb", reason="pip install duckdb to query stores with DuckDB")
    files = ", ".join(f"'{p}'" for p in duct.part_paths("samples"))
    got = duckdb.sql(f"select id, count(*) as n, max(age) as age, avg(tau) as tau from read_parquet([{files}]) "
                     "group by id order by id").df()
    ref = full_samples(duct).groupby("id").agg(n=("age", "size"), age=("age", "max"), tau=("tau", "mean"))
    ref = ref.reset_index()
    np.testing.assert_array_equal(got["id"], ref["id"])
    np.testing.assert_array_equal(got["n"], ref["n"])
    np.testing.assert_array_equal(got["age"], ref["age"])
    np.testing.assert_allclose(got["tau"], ref["tau"], rtol=1e-12)
    i = int(ref["id"].iloc[10])
    one = duckdb.sql(f"select * from read_parquet([{files}]) where id = {i} order by step").df()
    pd.testing.assert_frame_equal(one, duct.history(i).reset_index()[list(one.columns)], check_dtype=False)


def test_dask_over_parts_equals_pandas(duct):
    dd = pytest.importorskip("dask.dataframe", reason="pip install 'dask[dataframe]' to read stores with Dask")
    ddf = dd.read_parquet([str(p) for p in duct.part_paths("samples")])
    got = ddf.compute().sort_values(["id", "step"], ignore_index=True)
    pd.testing.assert_frame_equal(got, full_samples(duct), check_dtype=False)
    mean_tau = ddf.groupby("id")["tau"].mean().compute().sort_index()
    pd.testing.assert_series_equal(mean_tau, full_samples(duct).groupby("id")["tau"].mean(), check_names=False)


# ---------------------------------------------------------------------------------------------- CLI
def _cli():
    p = argparse.ArgumentParser(prog="hemosph")
    sub = p.add_subparsers(dest="cmd", required=True)
    add_store_cli(sub)
    add_cli(sub)
    return p


def test_store_cli(duct, tmp_path, capsys):
    p = _cli()
    a = p.parse_args(["store", "info", str(duct.path)])
    assert a.func(a) == 0
    text = capsys.readouterr().out
    info = duct.info()
    assert "samples" in text and "bytes per sample" in text and str(info["samples"]["rows"]) in text
    assert info["samples"]["parts"] == 3 and info["samples"]["rows"] == len(full_samples(duct))
    assert format_info(duct) in text
    a = p.parse_args(["store", "compact", str(duct.path), "--out", str(tmp_path / "c")])
    assert a.func(a) == 0 and (tmp_path / "c" / "manifest.json").is_file()
    assert json.loads((tmp_path / "c" / "manifest.json").read_text())["compacted"]["from"] == str(duct.path)
    a = p.parse_args(["store", "info", str(tmp_path / "missing")])
    assert a.func(a) == 2 and "no hemosph store" in capsys.readouterr().err


def test_export_cli(duct, tmp_path, capsys):
    pytest.importorskip("xarray", reason="export xarray needs xarray")
    pytest.importorskip("pyvista", reason="export vtk needs pyvista")
    p = _cli()
    a = p.parse_args(["export", "vtk", str(duct.path), "--out", str(tmp_path / "v")])
    assert a.func(a) == 0 and (tmp_path / "v" / "pathlines.vtp").is_file()
    from hemosph.io.export import _netcdf_engine

    a = p.parse_args(["export", "xarray", str(duct.path), "--out", str(tmp_path / "t.nc")])
    if _netcdf_engine() is None:
        assert a.func(a) == 2 and "netCDF" in capsys.readouterr().err
    else:
        assert a.func(a) == 0 and (tmp_path / "t.nc").is_file()
    with pytest.raises(SystemExit):
        p.parse_args(["export"])
