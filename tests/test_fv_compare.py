"""analysis.fv_compare on synthetic profiles, and a tiny end-to-end OpenFOAM run of validation/lv_simplified_fv.py."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import fv_compare as fvc

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "validation" / "lv_simplified_fv.py"


def _fv_profiles(ds=5e-4):
    """Smooth synthetic profiles on every line at both times (u linear in s, so interpolation is exact)."""
    frames = []
    for t in fvc.TIMES:
        for line in fvc.LINES:
            p = fvc.line_points(line, ds)
            p["u"] = 0.3 * p["s"] / p["s"].max() - 0.1 * t
            p["v"] = 0.2 - 2.0 * p["s"] + t
            p.insert(1, "time", t)
            frames.append(p)
    return pd.concat(frames, ignore_index=True)


def _write_fv(df, d, N):
    for t, g in df.groupby("time"):
        g[["line", "s", "x", "y", "u", "v"]].to_csv(fvc.fv_csv_path(d, N, t), index=False)


def test_line_points_ends():
    p = fvc.line_points("x=0.025", 2.5e-4)
    assert len(p) == 401 and np.allclose(p[["x", "y"]].iloc[0], [0.025, -0.10])
    assert np.allclose(p[["x", "y"]].iloc[-1], [0.025, 0.0]) and np.allclose(p["s"], p["y"] + 0.10)
    q = fvc.line_points("y=-0.05", 2.5e-4)
    assert len(q) == 201 and np.allclose(q["s"], q["x"]) and np.allclose(q["y"], -0.05)


def test_identical_profiles_zero_difference(tmp_path):
    fv = _fv_profiles()
    _write_fv(fv, tmp_path, 50)
    out = fvc.compare(fv[["line", "time", "s", "u", "v"]], tmp_path, 50)
    assert len(out) == len(fvc.LINES) * len(fvc.TIMES)
    cols = ["rms_u", "max_u", "rms_v", "max_v", "rms_u_frac", "max_u_frac", "rms_v_frac", "max_v_frac"]
    assert np.allclose(out[cols].to_numpy(), 0.0, atol=1e-12)
    assert (out["n"] > 0).all()


def test_known_offset_gives_that_rms(tmp_path):
    fv = _fv_profiles()
    _write_fv(fv, tmp_path, 100)
    # SPH at other s values (every 0.7 mm, off the FV points, some outside the line) with u offset by 0.02 m/s
    frames = []
    for t in fvc.TIMES:
        for line in fvc.LINES:
            length = fvc.line_points(line)["s"].max()
            s = np.arange(-0.002, length + 0.002, 7e-4)
            g = fv[(fv["line"] == line) & (fv["time"] == t)]
            u = np.interp(s, g["s"], g["u"]) + 0.02
            v = np.interp(s, g["s"], g["v"])
            frames.append(pd.DataFrame({"line": line, "time": t, "s": s, "u": u, "v": v}))
    sph = pd.concat(frames, ignore_index=True)
    out = fvc.compare(sph, tmp_path, 100, u_peak=0.4)
    assert np.allclose(out["rms_u"], 0.02) and np.allclose(out["max_u"], 0.02)
    assert np.allclose(out["rms_u_frac"], 0.05) and np.allclose(out["max_u_frac"], 0.05)
    assert np.allclose(out[["rms_v", "max_v"]].to_numpy(), 0.0, atol=1e-12)
    # the points outside [0, length] are dropped
    for r in out.itertuples():
        length = fvc.line_points(r.line)["s"].max()
        assert r.n == np.count_nonzero((np.arange(-0.002, length + 0.002, 7e-4) >= 0) &
                                       (np.arange(-0.002, length + 0.002, 7e-4) <= length + 1e-9))


def test_field_round_trip_is_bilinear_exact(tmp_path):
    """A linear field written on the grid and read back is reproduced exactly between the nodes (bilinear
    interpolation is exact for it); points outside are clipped onto the edge."""
    x, y = np.linspace(0.0, 0.05, 21), np.linspace(-0.10, 0.0, 41)
    X, Y = np.meshgrid(x, y, indexing="ij")
    fvc.write_field(fvc.fv_field_path(tmp_path, 7, 0.3), x, y, 2.0 * X - Y, 0.5 + 3.0 * Y)
    grid = fvc.read_field(tmp_path, 7, 0.3)
    rng = np.random.default_rng(1)
    px, py = rng.uniform(0, 0.05, 50), rng.uniform(-0.1, 0, 50)
    u, v = grid(px, py)
    assert np.allclose(u, 2.0 * px - py, atol=1e-6) and np.allclose(v, 0.5 + 3.0 * py, atol=1e-6)
    assert np.allclose(grid([0.06], [-0.2])[1], 0.5 + 3.0 * -0.1, atol=1e-6)
    with pytest.raises(FileNotFoundError, match="fv_field_N8"):
        fvc.read_field(tmp_path, 8, 0.3)
    with pytest.raises(ValueError, match="shape"):
        fvc.FVGrid(x, y, X[:, :-1], X)


def test_field_difference_and_binned_rms_of_a_known_offset():
    """Particles carrying the FV velocity plus (0.03, -0.04) m/s differ by 0.05 m/s = 0.125 u_peak in
    every bin that holds a particle; bins without one are NaN."""
    x, y = np.linspace(0.0, 0.05, 11), np.linspace(-0.10, 0.0, 21)
    X, Y = np.meshgrid(x, y, indexing="ij")
    grid = fvc.FVGrid(x, y, np.sin(40 * X), Y * Y)
    rng = np.random.default_rng(2)
    px, py = rng.uniform(0, 0.05, 400), rng.uniform(-0.05, 0, 400)  # the lower half left empty
    uf, vf = grid(px, py)
    d = fvc.field_difference(px, py, uf + 0.03, vf - 0.04, grid)
    assert np.allclose(d["du"], 0.03) and np.allclose(d["dv"], -0.04)
    m = fvc.binned_rms(d, np.linspace(0, 0.05, 3), np.linspace(-0.1, 0, 3))
    assert m.shape == (2, 2) and np.all(np.isnan(m[:, 0])) and np.allclose(m[:, 1], 0.05 / fvc.U_PEAK)


def test_overlay_figure(tmp_path):
    fv = _fv_profiles()
    _write_fv(fv, tmp_path, 50)
    fig = fvc.overlay_figure(fv[["line", "time", "s", "u", "v"]], tmp_path, 50, time=0.3)
    assert len(fig.axes) == 4 and fig.axes[0].get_ylabel() == "velocity [m/s]"
    fig.savefig(tmp_path / "o.png")
    assert (tmp_path / "o.png").stat().st_size > 0


def test_missing_fv_file(tmp_path):
    sph = pd.DataFrame({"line": ["x=0.025"], "time": [0.3], "s": [0.0], "u": [0.0], "v": [0.0]})
    with pytest.raises(FileNotFoundError):
        fvc.compare(sph, tmp_path, 50)


def _script():
    spec = importlib.util.spec_from_file_location("lv_simplified_fv", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_openfoam_tiny_case_end_to_end(tmp_path):
    mod = _script()
    if mod.find_openfoam() is None:
        pytest.skip("OpenFOAM is not installed: no pimpleFoam/blockMesh with an etc/bashrc was found "
                    "(apt-get install -y openfoam)")
    res = tmp_path / "res"
    cmd = [sys.executable, str(SCRIPT), "--cells", "10", "--t-end", "0.01", "--out", str(tmp_path / "runs"),
           "--results", str(res)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    df = pd.read_csv(res / "fv_N10_t0.01.csv")
    assert list(df.columns) == ["line", "s", "x", "y", "u", "v"]
    assert set(df["line"]) == set(fvc.LINES) and np.isfinite(df[["u", "v"]].to_numpy()).all()
    # flow has started: fluid moves downward below the inlet, no-slip at the walls
    g = df[df["line"] == "y=-0.02"]
    assert g["v"].min() < 0.0 and abs(g["v"].iloc[0]) < 1e-12 and abs(g["v"].iloc[-1]) < 1e-12
    diag = pd.read_csv(res / "fv_diagnostics.csv")
    u_in = 0.4 * (1 - ((0.01 - 0.3) / 0.3) ** 2)
    assert np.isclose(diag["Q_in"].iloc[0], u_in * 0.02, rtol=1e-3)
    assert np.isclose(diag["Q_out_net"].iloc[0], diag["Q_in"].iloc[0], rtol=1e-3)  # mass balance
    assert (res / "fv_summary.md").exists()
    grid = fvc.read_field(res, 10, 0.01)  # the whole field on the regular grid, consistent with the lines
    assert np.allclose(grid(g["x"], g["y"])[1], g["v"], atol=1e-6)


def test_script_exits_2_without_openfoam(tmp_path, monkeypatch, capsys):
    mod = _script()
    monkeypatch.setattr(mod, "find_openfoam", lambda: None)
    rc = mod.main(["--cells", "10", "--t-end", "0.01", "--out", str(tmp_path / "runs"), "--results", str(tmp_path)])
    assert rc == 2 and "OpenFOAM was not found" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_case_values_from_scene():
    c = _script().load_case()
    assert (c["x0"], c["x1"], c["y0"], c["y1"]) == (0.0, 0.05, -0.10, 0.0)
    assert c["inlet"] == (0.0, 0.02) and c["outlet"] == (0.03, 0.05)
    assert np.isclose(c["mu"], 0.0035) and c["u_peak"] == 0.4 and c["period"] == 0.6
    dx, segs, ny = _script().mesh_blocks(c, 50)
    assert np.isclose(dx, 1e-3) and ny == 100 and [(n, p) for _, _, n, p in segs] == [(20, "inlet"), (10, "wall"),
                                                                                         (20, "outlet")]
    with pytest.raises(ValueError):
        _script().mesh_blocks(c, 33)
