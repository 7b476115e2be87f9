"""SPH against the finite-volume reference for the simplified left ventricle (geometries/lv_simplified.toml).

Usage::

    python validation/lv_simplified_sph.py                         # dx = 0.5 mm, to t = 0.6 s
    python validation/lv_simplified_sph.py --dx 0.001 0.0005 0.00035 --t-end 0.6
    python validation/lv_simplified_sph.py --skip-run --dx 0.0005  # compare finished runs only
    python validation/lv_simplified_sph.py --set numerics.kernel=quartic --tag quartic   # a variant

For each dx it runs the scene (``hemosph.simulate`` into ``runs/lv_simplified_sph/<tag>dx<dx>``, frames
every 0.05 s), interpolates the fluid particles' velocity onto the lines of
:data:`analysis.fv_compare.LINES` at t = 0.3 and 0.6 s (Shepard-normalised SPH sum,
:func:`analysis.fields.interpolate`, the frame at that instant), and compares with the FV profiles of
the finest committed mesh (``validation/lv_simplified/fv_N200_t*.csv``, made by
``validation/lv_simplified_fv.py``): RMS and max of SPH - FV per line, in units of the inlet peak
velocity 0.4 m/s.  At t = 0.6 s only the lower lines are compared (y = -0.05 and -0.08 m, and the part
of x = 0.025 below y = -0.05 m): there the FV solution is mesh-independent, above it depends on the
outlet condition and the mesh (validation/lv_simplified/fv_summary.md).  Output in
validation/lv_simplified/: ``sph_profiles.csv``, ``sph_vs_fv.csv``, ``sph_vs_fv.md`` and overlay figures
``sph_vs_fv_<tag>dx<dx>_t<t>.png``.  Besides the lines, every fluid particle's own velocity at t = 0.3 s
is compared with the FV field at its position (the finest mesh's field, ``fv_field_N400_t0.3.npz``;
``sph_vs_fv_field.csv``; with ``--field-maps`` also maps ``sph_vs_fv_field_<tag>dx<dx>mm_t0.3.png``), and
with ``--field-maps`` the velocity vector map at t = 0.6 s (the paper's Figs. 4-5), SPH beside the FV field
``fv_field_N200_t0.6.npz``, ``sph_vs_fv_vectors_<tag>dx<dx>mm_t0.6.png``.  The target (issue 3): RMS <= 10 %
of the peak at dx = 0.5 mm, t = 0.3 s.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import hemosph  # noqa: E402
from analysis import fields, fv_compare, vortex  # noqa: E402
from hemosph.io.store import open_store  # noqa: E402
from hemosph.physics import neighbors  # noqa: E402
from hemosph.run.diagnostics import closest_fluid_pair  # noqa: E402

RESULTS = ROOT / "validation" / "lv_simplified"
RUNS = ROOT / "runs" / "lv_simplified_sph"
FV_N = 200
LOWER_Y = -0.05  # m: at t = 0.6 s only the flow below this line is compared


def _overrides(pairs) -> dict:
    out = {}
    for p in pairs or []:
        k, v = p.split("=", 1)
        try:  # TOML values (numbers, booleans, lists); bare words are strings
            out[k] = tomllib.loads(f"v = {v}")["v"]
        except tomllib.TOMLDecodeError:
            out[k] = v
    return out


def run_dir(tag: str, dx: float) -> Path:
    return RUNS / f"{tag}dx{dx * 1e3:g}mm"


def run(dx: float, t_end: float, tag: str, extra: dict) -> dict:
    """Run the scene at dx (a fresh store); returns wall time and size."""
    ov = {"numerics.dx": dx, "output.frame_interval": 0.05, "output.globals_interval": 0.005, **extra}
    scene = hemosph.load_scene("lv_simplified", ov)
    out = run_dir(tag, dx)
    if out.exists():
        import shutil

        shutil.rmtree(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = hemosph.simulate(scene, out=out, t_end=t_end)
    return {"wall_s": time.perf_counter() - t0, "steps": res.steps, "n_fluid": res.n_fluid}


def _has_frame(frames: pd.DataFrame, t: float) -> bool:
    """Whether the store's frames (``store.frames()``) hold one at t (within 1 ms)."""
    return not frames.empty and np.min(np.abs(frames["t"] - t)) <= 1e-3


def _numerics(store) -> tuple[float, float, str, np.ndarray]:
    """dx, the smoothing length h, the kernel and the outline (N, 2) of the store's scene."""
    sc = tomllib.loads((Path(store.path) / "scene.toml").read_text())
    dx = sc["numerics"]["dx"]
    return (dx, dx * sc["numerics"].get("h_factor", 1.25), sc["numerics"].get("kernel", "quartic"),
            np.asarray(sc["geometry"]["outline"], float))


def profiles(store, times=fv_compare.TIMES) -> pd.DataFrame:
    """u, v of the fluid along every line at each time (the frame nearest to it)."""
    _, h, kernel, _ = _numerics(store)
    rows = []
    frames = store.frames()
    for t in times:
        if not _has_frame(frames, t):
            continue
        snap = store.snapshot(t)
        for line in fv_compare.LINES:
            pts = fv_compare.line_points(line)
            val = fields.interpolate(snap, pts[["x", "y"]].to_numpy(), ["u", "v"], h, kernel=kernel)
            rows.append(pd.DataFrame({"line": line, "time": t, "s": pts["s"], "x": pts["x"], "y": pts["y"],
                                      "u": val["u"], "v": val["v"]}))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


FIELD_N = 400  # the finest FV mesh, whose field is kept at t = 0.3 s (fv_field_N400_t0.3.npz)
FIELD_T = 0.3
LEFT_BAND = 0.005  # m: the separated layer along the left wall under the inlet lies within this of x = 0


def field_difference(store, t: float = FIELD_T, N: int = FIELD_N) -> pd.DataFrame | None:
    """Every fluid particle's own velocity against the FV field at its position (no SPH interpolation):
    :func:`analysis.fv_compare.field_difference`; None without the frame or the FV field."""
    if not fv_compare.fv_field_path(RESULTS, N, t).exists() or not _has_frame(store.frames(), t):
        return None
    snap = store.snapshot(t)
    snap = snap[snap["kind"] == "fluid"]
    return fv_compare.field_difference(snap["x"], snap["y"], snap["u"], snap["v"], fv_compare.read_field(RESULTS, N, t))


def _region_rms(x, y, du, dv) -> tuple[dict, np.ndarray]:
    """RMS of du, dv (fractions of the inlet peak) over all points, those within :data:`LEFT_BAND` of the left
    wall in the upper half (the separated layer) and the rest; also that layer's mask."""
    x, y, du, dv = (np.asarray(a, float) for a in (x, y, du, dv))
    band = (x < LEFT_BAND) & (y > LOWER_Y)
    out = {}
    for name, m in (("all", np.ones_like(band)), ("left_layer", band), ("rest", ~band)):
        for c, d in (("u", du), ("v", dv)):
            out[f"rms_{c}_{name}"] = float(np.sqrt(np.mean(d[m] ** 2)) / fv_compare.U_PEAK) if m.any() else np.nan
    return out, band


def field_summary(diff: pd.DataFrame) -> dict:
    """:func:`_region_rms` of SPH - FV over the particles, with their number and the layer's share."""
    rms, band = _region_rms(diff["x"], diff["y"], diff["du"], diff["dv"])
    return {"n": len(diff), **rms, "share_left_layer": float(band.mean())}


def field_mesh_check(coarse: int = 200, t: float = FIELD_T) -> dict | None:
    """The reference's own uncertainty on the same measure: FV mesh ``coarse`` against :data:`FIELD_N` at the
    grid points (:func:`_region_rms`); None without both fields."""
    try:
        a, b = (np.load(fv_compare.fv_field_path(RESULTS, n, t)) for n in (coarse, FIELD_N))
    except FileNotFoundError:
        return None
    X, Y = np.meshgrid(a["x"], a["y"], indexing="ij")
    d = {c: a[c].astype(float) - b[c].astype(float) for c in ("u", "v")}
    return {"N": coarse, **_region_rms(X, Y, d["u"], d["v"])[0]}


def field_figure(diff: pd.DataFrame, title: str):
    """FV speed, SPH speed (the particles) and the binned RMS difference, side by side."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 6.2), constrained_layout=True)
    axes = fig.subplots(1, 3, sharey=True)
    vmax = float(np.nanmax(np.hypot(diff["u_fv"], diff["v_fv"])))
    for ax, (name, u, v) in zip(axes[:2], ((f"FV (OpenFOAM, N = {FIELD_N})", "u_fv", "v_fv"), ("SPH", "u", "v"))):
        sc = ax.scatter(diff["x"] * 1e3, diff["y"] * 1e3, c=np.hypot(diff[u], diff[v]), s=1.0, cmap="viridis",
                        vmin=0.0, vmax=vmax, rasterized=True)
        ax.set_title(f"{name}: speed [m/s]")
    fig.colorbar(sc, ax=axes[:2], shrink=0.8)
    xe = np.arange(0.0, 0.05 + 1e-9, 0.0025)
    ye = np.arange(-0.10, 1e-9, 0.0025)
    m = fv_compare.binned_rms(diff, xe, ye)
    im = axes[2].pcolormesh(xe * 1e3, ye * 1e3, m.T, cmap="magma_r", vmin=0.0, vmax=0.5)
    axes[2].set_title("RMS |SPH - FV| / 0.4 m/s (2.5 mm bins)")
    fig.colorbar(im, ax=axes[2], shrink=0.8)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
    axes[0].set_ylabel("y [mm]")
    fig.suptitle(title)
    return fig


VECTOR_T = 0.6  # the paper's Figs. 4-5: the velocity vector map at the end of the cycle
VECTOR_N = 200  # the FV mesh whose field is kept at that instant (fv_field_N200_t0.6.npz)
VECTOR_SPACING = 0.002  # m between arrows


def _grids(store, t: float, spacing: float, N: int):
    """The store's fluid velocity at t on the cell centres of a grid ``spacing`` apart over the outline's box
    (Shepard-normalised interpolation, :func:`analysis.vortex.grid_snapshot`) and the FV field
    ``fv_field_N<N>_t<t>.npz`` sampled bilinearly at the same points: ``X, Y, (U, V), (U_fv, V_fv) or None``."""
    _, h, kernel, outline = _numerics(store)
    (x0, y0), (x1, y1) = outline.min(axis=0), outline.max(axis=0)
    half = spacing / 2
    X, Y, U, V = vortex.grid_snapshot(store.snapshot(t), spacing, (x0 + half, x1 - half, y0 + half, y1 - half), h,
                                      kernel)
    fv = None
    if fv_compare.fv_field_path(RESULTS, N, t).exists():
        uv = fv_compare.read_field(RESULTS, N, t).sample(X.ravel(), Y.ravel())
        fv = (uv[:, 0].reshape(X.shape), uv[:, 1].reshape(X.shape))
    return X, Y, (U, V), fv


def vector_figure(store, t: float = VECTOR_T, N: int = VECTOR_N, spacing: float = VECTOR_SPACING):
    """Velocity vectors at t, SPH (:func:`_grids`) beside FV (its field sampled bilinearly at the same points)
    when ``fv_field_N<N>_t<t>.npz`` exists; both on one colour scale.  None without the frame."""
    from matplotlib.figure import Figure

    from analysis.report import draw_vectors

    if not _has_frame(store.frames(), t):
        return None
    dx, _, _, outline = _numerics(store)
    (x0, y0), (x1, y1) = outline.min(axis=0), outline.max(axis=0)
    X, Y, sph, fv = _grids(store, t, spacing, N)
    panels = [(f"SPH, dx = {dx * 1e3:g} mm", *sph)]
    if fv is not None:
        panels.insert(0, (f"FV (OpenFOAM, N = {N})", *fv))
    vmax = max(float(np.nanmax(np.hypot(u, v))) for _, u, v in panels)
    fig = Figure(figsize=(4.2 * len(panels) + 1.0, 7.4), constrained_layout=True)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for i, (ax, (name, u, v)) in enumerate(zip(axes, panels)):
        draw_vectors(fig, ax, X, Y, u, v, outline=outline, vmax=vmax, spacing=spacing, title=name,
                     colorbar=i == len(panels) - 1)
        ax.set_aspect("equal", adjustable="box")  # the same frame on every panel
        ax.set_xlim(x0 - spacing, x1 + spacing)
        ax.set_ylim(y0 - spacing, y1 + spacing)
    fig.suptitle(f"simplified LV, velocity at t = {t:g} s")
    return fig


VORTEX_T = 0.6  # s: the vortices at the end of the cycle, where the lower half's lines differ most
VORTEX_SPACING = 0.0005  # m: the grid both fields are identified on
VORTEX_RADIUS = 0.002  # m: Graftieaux's neighbourhood
VORTICES = {1: "main (counter-clockwise)", -1: "shed from the left wall (clockwise)"}


def _strongest_cores(X, Y, U, V, min_area: float) -> list[dict]:
    """The strongest Gamma2 core of each sign (:func:`analysis.vortex.find_cores` with the default filters
    of :func:`analysis.vortex.filter_cores`): centre [m], circulation [m^2/s], area [m^2]."""
    cores = vortex.find_cores(X, Y, U, V, radius=VORTEX_RADIUS, radius_units="m")
    cores, _ = vortex.filter_cores(cores, min_area=min_area, min_circulation_fraction=0.05)
    out = []
    for sign, name in VORTICES.items():
        c = cores[cores["sign"] == sign]
        if len(c):
            r = c.loc[c["circulation"].abs().idxmax()]
            out.append({"vortex": name, "xc": float(r.xc), "yc": float(r.yc), "circulation": float(r.circulation),
                        "area": float(r.area)})
    return out


def vortex_rows(store, t: float = VORTEX_T) -> list[dict] | None:
    """The main and the shed vortex at t in the store (the fluid interpolated onto a grid of
    :data:`VORTEX_SPACING`, cores no smaller than the kernel's support disc) and in the FV field
    ``fv_field_N200_t<t>.npz`` on the same grid (variant ``FV``); None without the frame."""
    if not _has_frame(store.frames(), t):
        return None
    _, h, kernel, _ = _numerics(store)
    X, Y, sph, fv = _grids(store, t, VORTEX_SPACING, VECTOR_N)
    rows = [{"source": "SPH", **r} for r in _strongest_cores(X, Y, *sph, vortex.min_core_area(h, kernel))]
    if fv is not None:
        rows += [{"source": f"FV N={VECTOR_N}", **r} for r in _strongest_cores(X, Y, *fv, 0.0)]
    return [{"time": t, **r} for r in rows]


def compared(prof: pd.DataFrame) -> pd.DataFrame:
    """The points compared: every line at t = 0.3 s, the lower half only at t = 0.6 s."""
    late = np.isclose(prof["time"], 0.6)
    keep = ~late | (prof["y"] <= LOWER_Y + 1e-9)
    return prof[keep & np.isfinite(prof["u"]) & np.isfinite(prof["v"])]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.0005])
    ap.add_argument("--t-end", type=float, default=0.6)
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="scene override for every run")
    ap.add_argument("--tag", default="", help="prefix of the run names (for variants)")
    ap.add_argument("--skip-run", action="store_true", help="compare finished runs only")
    ap.add_argument("--field-maps", action="store_true",
                    help="also draw the whole-field maps sph_vs_fv_field_<tag>dx<dx>mm_t0.3.png (the table row is "
                         "written either way) and the vector maps sph_vs_fv_vectors_<tag>dx<dx>mm_t0.6.png")
    a = ap.parse_args(argv)
    extra = _overrides(a.set)
    RESULTS.mkdir(parents=True, exist_ok=True)
    all_prof, all_cmp, info, field_new, vortices = [], [], [], [], []
    for dx in a.dx:
        meta = _earlier_meta(a.tag or "default", dx) if a.skip_run else run(dx, a.t_end, a.tag, extra)
        store = open_store(run_dir(a.tag, dx))
        prof = profiles(store)
        if prof.empty:
            print(f"dx = {dx}: no frames at the compared times", file=sys.stderr)
            continue
        prof.insert(0, "dx", dx)
        prof.insert(0, "variant", a.tag or "default")
        all_prof.append(prof)
        cmp = fv_compare.compare(compared(prof), RESULTS, FV_N)
        cmp.insert(0, "dx", dx)
        cmp.insert(0, "variant", a.tag or "default")
        all_cmp.append(cmp)
        diff = field_difference(store)
        if diff is not None:
            field_new.append({"variant": a.tag or "default", "dx": dx, "N": FIELD_N, "time": FIELD_T,
                           **field_summary(diff)})
            if a.field_maps:
                fig = field_figure(diff, f"simplified LV, t = {FIELD_T:g} s, SPH dx = {dx * 1e3:g} mm "
                                         f"({a.tag or 'default'}) against FV")
                fig.savefig(RESULTS / f"sph_vs_fv_field_{a.tag}dx{dx * 1e3:g}mm_t{FIELD_T:g}.png", dpi=110)
        for r in vortex_rows(store) or []:
            vortices.append({"variant": a.tag or "default", "dx": dx, **r})
        if a.field_maps and (fig := vector_figure(store)) is not None:
            fig.savefig(RESULTS / f"sph_vs_fv_vectors_{a.tag}dx{dx * 1e3:g}mm_t{VECTOR_T:g}.png", dpi=110)
        g = store.globals()
        info.append({"variant": a.tag or "default", "dx": dx, "status": store.status, **meta,
                     "max_ledger_error": float(np.max(np.abs(g["ledger_error"]))) if "ledger_error" in g else np.nan,
                     "t_reached": float(g["t"].max()) if len(g) else 0.0,
                     "max_drho": float(g["max_density_variation"].max()) if len(g) else np.nan,
                     "closest_pair_dx": closest_pair(store, dx)})
        for t in fv_compare.TIMES:
            if np.any(np.isclose(prof["time"], t)):
                fig = fv_compare.overlay_figure(prof, RESULTS, FV_N, t, sph_label=f"SPH dx = {dx * 1e3:g} mm")
                fig.savefig(RESULTS / f"sph_vs_fv_{a.tag}dx{dx * 1e3:g}mm_t{t:g}.png", dpi=110)
    if not all_cmp:
        return 1
    profs = _merge(RESULTS / "sph_profiles.csv", pd.concat(all_prof), ["variant", "dx"])
    table = _merge(RESULTS / "sph_vs_fv.csv", pd.concat(all_cmp), ["variant", "dx"])
    runs = _merge(RESULTS / "sph_runs.csv", pd.DataFrame(info), ["variant", "dx"])
    field_rows = (_merge(RESULTS / "sph_vs_fv_field.csv", pd.DataFrame(field_new), ["variant", "dx"]) if field_new
                  else _read_csv(RESULTS / "sph_vs_fv_field.csv"))
    vortex_table = (_merge(RESULTS / "sph_vortices.csv", pd.DataFrame(vortices), ["variant", "dx"]) if vortices
                    else _read_csv(RESULTS / "sph_vortices.csv"))
    _write_md(table, runs, " ".join(sys.argv), wall_layers(profs), against_meshes(profs), field_rows, vortex_table)
    print(table.to_string(index=False))
    return 0


def closest_pair(store, dx: float) -> float:
    """Smallest distance between two fluid particles over the stored frames, in units of dx: the solver's
    clumping measure (:func:`hemosph.run.diagnostics.closest_fluid_pair`) on each frame, so an upper bound of
    the running minimum the stability map's disorder class (below 0.5 dx) reads every 10 steps."""
    best = np.inf
    for t in store.frames()["t"].to_numpy()[1:]:
        f = store.snapshot(float(t))
        f = f[f["kind"] == "fluid"]
        x, y = f["x"].to_numpy(), f["y"].to_numpy()
        nl = neighbors.build("cell_list", x, y, 2.0 * dx)  # pairs closer than 2 dx are all that matter
        d = closest_fluid_pair(x, y, np.zeros(len(f), np.int8), nl.offset, nl.index, 0.0)[0]
        best = min(best, d / dx)
    return best


def _earlier_meta(variant: str, dx: float) -> dict:
    """wall_s, steps, n_fluid of the run as an earlier call recorded them (a --skip-run call keeps them)."""
    path = RESULTS / "sph_runs.csv"
    if not path.exists():
        return {}
    old = pd.read_csv(path)
    row = old[(old["variant"] == variant) & np.isclose(old["dx"], dx)]
    if row.empty:
        return {}
    return {k: row.iloc[0][k] for k in ("wall_s", "steps", "n_fluid") if k in row and pd.notna(row.iloc[0][k])}


def _merge(path: Path, new: pd.DataFrame, keys) -> pd.DataFrame:
    """Replace the rows of ``new``'s (variant, dx) in the CSV at ``path`` (other variants are kept)."""
    if path.exists():
        old = pd.read_csv(path)
        drop = old.set_index(keys).index.isin(new.set_index(keys).index)
        new = pd.concat([old[~drop], new], ignore_index=True)
    new = new.sort_values(keys).reset_index(drop=True)
    new.to_csv(path, index=False)
    return new


WALL_BANDS = (0.0, 0.002, 0.005)  # m: points closer than this to a side wall (x = 0 or 0.05 m) left out


def wall_layers(profs: pd.DataFrame, line: str = "y=-0.02", t: float = 0.3) -> pd.DataFrame:
    """RMS of SPH - FV on one horizontal line without the points within each of :data:`WALL_BANDS` of the
    side walls (fractions of the inlet peak): how much of the difference sits in the wall layers, which
    FV resolves (a separated layer with counter-flow along the left wall under the inlet) and where the
    SPH interpolation, a Shepard sum over fluid particles, reads the nearest particles' velocity rather
    than the no-slip value."""
    fv = fv_compare.read_fv(RESULTS, FV_N, [t])
    rows = []
    for (variant, dx), g in profs[(profs["line"] == line) & np.isclose(profs["time"], t)].groupby(["variant", "dx"]):
        g = g[np.isfinite(g["u"]) & np.isfinite(g["v"])]
        for band in WALL_BANDS:
            keep = (g["s"] >= band) & (g["s"] <= 0.05 - band)
            cmp = fv_compare.compare_profiles(g[keep], fv)
            if len(cmp):
                rows.append({"variant": variant, "dx": dx, "band_mm": band * 1e3, "n": int(cmp["n"].iloc[0]),
                             "rms_u": float(cmp["rms_u_frac"].iloc[0]), "rms_v": float(cmp["rms_v_frac"].iloc[0])})
    return pd.DataFrame(rows)


def against_meshes(profs: pd.DataFrame, t: float = 0.3) -> pd.DataFrame:
    """RMS of SPH - FV per line at ``t`` against every FV mesh with profiles in validation/lv_simplified/
    (``fv_N{N}_t{t}.csv``), fractions of the inlet peak: how much of the SPH - FV figure is the reference's
    own mesh dependence.  One row per (variant, dx, N, line)."""
    meshes = sorted(int(f.stem.split("_t")[0][4:]) for f in RESULTS.glob(f"fv_N*_t{t:g}.csv"))
    at = profs[np.isclose(profs["time"], t) & np.isfinite(profs["u"]) & np.isfinite(profs["v"])]
    rows = []
    for N in meshes:
        fv = fv_compare.read_fv(RESULTS, N, [t])
        for (variant, dx), g in at.groupby(["variant", "dx"]):
            for r in fv_compare.compare_profiles(g, fv).itertuples():
                rows.append({"variant": variant, "dx": dx, "N": N, "line": r.line,
                             "rms_u": r.rms_u_frac, "rms_v": r.rms_v_frac})
    return pd.DataFrame(rows)


def _read_csv(path: Path) -> pd.DataFrame | None:
    return pd.read_csv(path) if path.exists() else None


def _write_md(table: pd.DataFrame, runs: pd.DataFrame, cmd: str, walls: pd.DataFrame | None = None,
              meshes: pd.DataFrame | None = None, field_rows: pd.DataFrame | None = None,
              vortices: pd.DataFrame | None = None) -> None:
    lines = ["# Simplified LV: SPH against finite volume (OpenFOAM pimpleFoam, N = 200)", "",
             f"Made by `{cmd}` (the latest call; rows of other variants/dx are kept from earlier calls).", "",
             "Differences SPH - FV in units of the inlet peak velocity 0.4 m/s. t = 0.3 s: every line; "
             "t = 0.6 s: only y <= -0.05 m (where the FV solution is mesh-independent).", "",
             "| variant | dx mm | t s | line | n | RMS u | max u | RMS v | max v |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(f"| {r.variant} | {r.dx * 1e3:g} | {r.time:g} | {r.line} | {r.n} | {r.rms_u_frac:.3f} | "
                     f"{r.max_u_frac:.3f} | {r.rms_v_frac:.3f} | {r.max_v_frac:.3f} |")
    if walls is not None and len(walls):
        lines += ["", "## Where the difference on y = -0.02 m sits (t = 0.3 s)", "",
                  "RMS of SPH - FV (fractions of 0.4 m/s) with the points closer than the band to a side wall "
                  "left out (`wall_layers`): along the left wall under the inlet FV resolves a separated layer "
                  "(v from 0 through +0.04 m/s to -0.33 m/s within 4 mm), while the SPH profile, a Shepard sum "
                  "over fluid particles, reads the nearest particles' -0.18 to -0.28 m/s there (0.35 and 1 mm).", "",
                  "| variant | dx mm | band mm | n | RMS u | RMS v |", "|---|---|---|---|---|---|"]
        lines += [f"| {r.variant} | {r.dx * 1e3:g} | {r.band_mm:g} | {r.n} | {r.rms_u:.3f} | {r.rms_v:.3f} |"
                  for r in walls.itertuples()]
    if meshes is not None and len(meshes):
        ns = sorted(meshes["N"].unique())
        lines += ["", "## Against each FV mesh (t = 0.3 s)", "",
                  "RMS of SPH - FV (fractions of 0.4 m/s, u / v) against the FV solution on each mesh "
                  f"(N cells across the width: dx_FV = 50 mm / N; `against_meshes`): the table above uses N = {FV_N}.  "
                  "Where the columns differ, the figure above is partly the reference's own mesh dependence.", "",
                  "| variant | dx mm | line | " + " | ".join(f"N = {n}" for n in ns) + " |",
                  "|---|---|---|" + "---|" * len(ns)]
        for (variant, dx, line), g in meshes.groupby(["variant", "dx", "line"]):
            by = {r.N: f"{r.rms_u:.3f} / {r.rms_v:.3f}" for r in g.itertuples()}
            lines.append(f"| {variant} | {dx * 1e3:g} | {line} | " + " | ".join(by.get(n, "") for n in ns) + " |")
    if field_rows is not None and len(field_rows):
        lines += ["", f"## The whole field, at the particles (t = {FIELD_T:g} s)", "",
                  f"Every fluid particle's own velocity against the FV field (N = {FIELD_N}, kept on a 0.25 mm grid, "
                  "`fv_field_N400_t0.3.npz`) at its position: no SPH interpolation (`field_difference`).  RMS of "
                  "SPH - FV, u / v, fractions of 0.4 m/s, over all particles, over those within "
                  f"{LEFT_BAND * 1e3:g} mm of the left wall in the upper half (y > {LOWER_Y:g} m: the separated "
                  "layer FV resolves under the inlet) and over the rest.  Maps: "
                  "`sph_vs_fv_field_<variant>dx<dx>mm_t0.3.png`.", "",
                  "| variant | dx mm | particles | all | left layer | rest | left layer's share of particles |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {r.variant} | {r.dx * 1e3:g} | {r.n} | {r.rms_u_all:.3f} / {r.rms_v_all:.3f} | "
                  f"{r.rms_u_left_layer:.3f} / {r.rms_v_left_layer:.3f} | {r.rms_u_rest:.3f} / {r.rms_v_rest:.3f} | "
                  f"{r.share_left_layer:.3f} |" for r in field_rows.itertuples()]
        mc = field_mesh_check()
        if mc is not None:
            lines += ["", f"The reference's own mesh dependence on the same measure (FV N = {mc['N']} against "
                          f"N = {FIELD_N} at the grid points): all {mc['rms_u_all']:.3f} / {mc['rms_v_all']:.3f}, "
                          f"left layer {mc['rms_u_left_layer']:.3f} / {mc['rms_v_left_layer']:.3f}, rest "
                          f"{mc['rms_u_rest']:.3f} / {mc['rms_v_rest']:.3f}."]
    if vortices is not None and len(vortices):
        lines += ["", f"## The vortices at t = {VORTEX_T:g} s", "",
                  "The strongest vortex core of each sense of rotation (Graftieaux et al. 2001 Gamma2 cores, "
                  f"`analysis.vortex.find_cores`, radius {VORTEX_RADIUS * 1e3:g} mm, on a {VORTEX_SPACING * 1e3:g} mm "
                  "grid; SPH cores no smaller than the kernel's support disc) in SPH and in the FV field "
                  f"`fv_field_N{VECTOR_N}_t{VORTEX_T:g}.npz` on the same grid: the main vortex under the openings "
                  "and the one shed from the left wall in the deceleration, whose lower flank the y = -0.05 m "
                  "line crosses.  Centre in mm, circulation in m^2/s, area in mm^2.  Vector maps: "
                  "`sph_vs_fv_vectors_<variant>dx<dx>mm_t0.6.png`.", "",
                  "| variant | dx mm | source | vortex | centre x, y | circulation | area |",
                  "|---|---|---|---|---|---|---|"]
        fv = vortices[vortices["source"] != "SPH"].drop_duplicates(["source", "vortex"])  # the same on every row
        for r in pd.concat([fv.assign(variant="-", dx=np.nan), vortices[vortices["source"] == "SPH"]]).itertuples():
            d = "-" if np.isnan(r.dx) else f"{r.dx * 1e3:g}"
            lines.append(f"| {r.variant} | {d} | {r.source} | {r.vortex} | {r.xc * 1e3:.1f}, {r.yc * 1e3:.1f} | "
                         f"{r.circulation:.4f} | {r.area * 1e6:.0f} |")
    lines += ["", "## Runs", "", "| " + " | ".join(runs.columns) + " |", "|" + "---|" * len(runs.columns)]
    lines += ["| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r) + " |"
              for r in runs.itertuples(index=False)]
    (RESULTS / "sph_vs_fv.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
