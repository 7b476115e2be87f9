"""validation/lv_simplified_sph.py's vector map (the paper's Figs. 4-5) on a tiny store of the simplified LV:
the FV panel shows the FV field at the arrows' points, the SPH panel the store's interpolated velocity."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from matplotlib.quiver import Quiver

import hemosph
from analysis import fv_compare as fvc

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("lv_simplified_sph", ROOT / "validation" / "lv_simplified_sph.py")
S = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(S)


@pytest.fixture(scope="module")
def tiny_store(compiled, tmp_path_factory):
    scene = hemosph.load_scene("lv_simplified", {"numerics.dx": 0.0025, "output.frame_interval": 0.005,
                                                 "output.progress": False})
    out = tmp_path_factory.mktemp("lv_simplified") / "run"
    hemosph.simulate(scene, out=out, t_end=0.01)
    return hemosph.open_store(out)


def _quivers(fig):
    return [c for ax in fig.axes for c in ax.collections if isinstance(c, Quiver)]


def test_vector_map_fv_panel_is_the_fv_field(tiny_store, tmp_path, monkeypatch):
    monkeypatch.setattr(S, "RESULTS", tmp_path)
    x, y = np.linspace(0.0, 0.05, 21), np.linspace(-0.10, 0.0, 41)
    X, Y = np.meshgrid(x, y, indexing="ij")
    fvc.write_field(fvc.fv_field_path(tmp_path, 7, 0.01), x, y, 2.0 * X - Y, 0.5 + 3.0 * Y)
    fig = S.vector_figure(tiny_store, t=0.01, N=7, spacing=0.005)
    fv, sph = _quivers(fig)
    px, py = fv.X, fv.Y
    assert len(px) == 10 * 20  # every cell centre of a 5 mm grid over the 0.05 x 0.10 m cavity
    assert np.allclose(fv.U, 2.0 * px - py, atol=1e-6) and np.allclose(fv.V, 0.5 + 3.0 * py, atol=1e-6)
    # the SPH panel (arrows 2.5 mm below the top edge): the inflow (U(0.01 s) = 0.026 m/s downwards) under the
    # inlet, about as much leaving under the outlet (the same width; slower next to its side walls), slower flow
    # in the lower half
    u_in = 0.4 * (1 - ((0.01 - 0.3) / 0.3) ** 2)
    top = sph.Y > -0.005
    inlet, outlet = top & (sph.X < 0.02), top & (sph.X > 0.03)
    assert np.all(sph.V[inlet] < 0) and 0.5 < -np.mean(sph.V[inlet]) / u_in < 1.2
    assert np.all(sph.V[outlet] > 0) and 0.5 < np.mean(sph.V[outlet]) / u_in < 1.2
    assert np.max(np.hypot(sph.U, sph.V)[sph.Y < -0.05]) < 0.3 * u_in


def test_vector_map_without_fv_field_or_frame(tiny_store, tmp_path, monkeypatch):
    monkeypatch.setattr(S, "RESULTS", tmp_path)
    assert len(_quivers(S.vector_figure(tiny_store, t=0.01, N=7, spacing=0.005))) == 1  # SPH alone
    assert S.vector_figure(tiny_store, t=0.3) is None  # no frame there


def test_vortex_rows_find_the_fv_fields_vortices(tiny_store, tmp_path, monkeypatch):
    """Two Lamb-Oseen vortices written as the FV field at t: one row for each, the right sense of rotation,
    the centre within two grid spacings (each vortex's flow past the other moves its Gamma1 peak by about
    one)."""
    from analysis.vortex import lamb_oseen

    monkeypatch.setattr(S, "RESULTS", tmp_path)
    x, y = np.linspace(0.0, 0.05, 201), np.linspace(-0.10, 0.0, 401)
    X, Y = np.meshgrid(x, y, indexing="ij")
    u1, v1 = lamb_oseen(X, Y, 0.008, 0.004, 0.025, -0.013)
    u2, v2 = lamb_oseen(X, Y, -0.008, 0.003, 0.0095, -0.034)
    fvc.write_field(fvc.fv_field_path(tmp_path, S.VECTOR_N, 0.01), x, y, u1 + u2, v1 + v2)
    rows = [r for r in S.vortex_rows(tiny_store, t=0.01) if r["source"] != "SPH"]
    got = {r["vortex"]: r for r in rows}
    assert set(got) == set(S.VORTICES.values())
    main, shed = got[S.VORTICES[1]], got[S.VORTICES[-1]]
    tol = 2 * S.VORTEX_SPACING
    assert abs(main["xc"] - 0.025) < tol and abs(main["yc"] + 0.013) < tol and main["circulation"] > 0
    assert abs(shed["xc"] - 0.0095) < tol and abs(shed["yc"] + 0.034) < tol and shed["circulation"] < 0
    assert S.vortex_rows(tiny_store, t=0.3) is None  # no frame there
