"""The main job behind ``make run``: the default scene at a resolution that finishes in minutes.

Default (``--scene lv_beating``): the beating left ventricle (geometries/lv_beating.toml: walls contracting over
a 0.8 s cardiac cycle, mitral and aortic valves at the base) at its default dx = 1 mm, every fluid particle
tracked (shear history, residence time), run after its settling until its flow is periodic
(:mod:`hemosph.run.periodic`, at least ``periodic.min_cycles`` = 3 and at most ``--max-cycles`` = 10 cycles),
written to ``runs/main/lv_beating``; then the analysis report (:func:`analysis.report.make_report`) of the last
cycle, the periodic one, in ``runs/main/report/``: velocity vector maps at the paper's instants, pathlines, the
residence-time map and distribution, the washout curve, the four components at the valves, the vortex-centre
track, shear-exposure distributions, the periodicity and the criterion per cycle, the per-cycle residence
pieces, FTLE maps, wall shear stress, the Eulerian residence-time cross-check and a summary.md linking them with
the run's parameters.  Its wall time: benchmarks/results/mainjob_time.md.

``--scene lv_realistic``: the rigid paper LV (the paper's validation scene; aortic outlet always open) the same
way, the criterion over its chamber below the mitral annulus (``periodic.region`` in its scene file).
``--cycles N`` runs N cycles instead, without the criterion (the committed validation/lv_realistic report:
three).

``--scene cavity``: the lid-driven cavity at Re = 1000 (the paper's validation case) at dx = L/60 to
t = 30 L/U with the centreline comparison against Ghia et al. (1982) and the vector map.

    python -m hemosph.app.mainjob [--scene lv_beating|lv_realistic|cavity] [--out runs/main]
                                  [--max-cycles 10 | --cycles N] [--dx 0.001]
"""

from __future__ import annotations

import argparse
import shutil
import time
from dataclasses import dataclass
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hemosph.app.mainjob", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", choices=("lv_beating", "lv_realistic", "cavity"), default="lv_beating")
    ap.add_argument("--out", default="runs/main")
    ap.add_argument("--max-cycles", type=int, default=10,
                    help="LV scenes: stop at the periodic state, or after this many cycles (default 10)")
    ap.add_argument("--cycles", type=int, help="LV scenes: run exactly this many cycles, without the criterion")
    ap.add_argument("--t-end", type=float, default=30.0, help="end time (cavity), s")
    ap.add_argument("--dx", type=float, help="particle spacing, m (default: 1 mm for the LV, L/60 for the cavity)")
    a = ap.parse_args(argv)
    if a.scene in ("lv_realistic", "lv_beating"):
        return lv_job(Path(a.out), a.cycles, a.dx, a.scene, max_cycles=None if a.cycles else a.max_cycles)
    return cavity_job(Path(a.out), a.t_end, a.dx or 1 / 60)


#: where `python -m hemosph.app.mainjob --scene lv_realistic` leaves the rigid LV's store (the study notebooks'
#: store), and where a copy run with --out runs/main_lv does
MAIN_STORES = (Path("runs") / "main" / "lv_realistic", Path("runs") / "main_lv" / "lv_realistic")


def finished_lv_store(root: Path, *, run_if_missing: bool = False, min_cycles: int = 2) -> Path | None:
    """The first of :data:`MAIN_STORES` (below ``root``) holding a finished realistic-LV run of at least
    ``min_cycles`` cycles; with ``run_if_missing`` the main job is run into ``root/runs/main`` when there is
    none (three cycles of the rigid LV, about 9-12 minutes on 2 cores).  Used by the study notebooks."""
    import hemosph
    from analysis import residence

    def find():
        for rel in MAIN_STORES:
            p = Path(root) / rel
            if (p / "manifest.json").is_file():
                st = hemosph.open_store(p)
                period = float(residence.scene_dict(st).get("inlet", {}).get("period", 0.8))
                if st.status == "finished" and residence.store_t_end(st) >= min_cycles * period * (1 - 1e-9):
                    return p
        return None

    found = find()
    if found is None and run_if_missing:
        print(f"no finished main-job store below {root} ({', '.join(map(str, MAIN_STORES))}): running the main job")
        lv_job(Path(root) / "runs" / "main", 3, None, "lv_realistic")
        found = find()
        if found is None:
            raise RuntimeError("the main job did not leave a finished store")
    return found


def study_store(out: Path, *, small: bool, given: str | None, root: Path) -> Path:
    """The store a study notebook analyses: ``given`` (HEMOSPH_NOTEBOOK_STORE) if set; in small mode a fresh
    synthetic duct store below ``out`` (hemosph.app.testing, plug flow, written in a second without the solver);
    otherwise the main job's finished store below ``root`` (:func:`finished_lv_store`, running the main job
    if there is none)."""
    import shutil as _shutil

    from hemosph.app.testing import write_synthetic_store

    if given:
        return Path(given)
    if small:
        run_dir = Path(out) / "synthetic-duct"
        if run_dir.exists():
            _shutil.rmtree(run_dir)
        write_synthetic_store(run_dir, "duct", n_samples=50)  # 0.245 s of plug flow, two flow-through times
        return run_dir
    return finished_lv_store(root, run_if_missing=True)


@dataclass(frozen=True)
class Notebook:
    """What a study notebook starts from (:func:`notebook_setup`)."""

    small: bool  # HEMOSPH_NOTEBOOK_SMALL=1: the synthetic duct instead of the main job's store
    out: Path  # where the notebook writes (HEMOSPH_NOTEBOOK_OUT, default runs/notebooks, / its name)
    given: str | None  # HEMOSPH_NOTEBOOK_STORE: a store to analyse instead
    root: Path  # the checkout (editable install), else the working directory
    t_start: float  # perf_counter at set-up, for the notebook's closing time line


@dataclass(frozen=True)
class StudyStore:
    """The store a study notebook analyses and what every study reads first (:func:`open_study`)."""

    run_dir: Path
    store: object  # hemosph.io.store.Store
    scene: dict  # the store's scene.toml as a dict
    name: str
    t_end: float  # s
    outline: object  # the wall polygon (N, 2) or None


def open_study(nb: Notebook) -> StudyStore:
    """Open the notebook's store (:func:`study_store`: given, the synthetic duct, or the main job's) and print
    it and its scene's description."""
    import hemosph
    from analysis import residence

    run_dir = study_store(nb.out, small=nb.small, given=nb.given, root=nb.root)
    store = hemosph.open_store(run_dir)
    sc = residence.scene_dict(store)
    name = sc.get("scene", {}).get("name", run_dir.name)
    print(store)
    print(f"scene {name}: {sc.get('scene', {}).get('description', '')}")
    return StudyStore(run_dir, store, sc, name, residence.store_t_end(store), residence.store_outline(store))


@dataclass(frozen=True)
class StudyCycle:
    """The cycle a study notebook counts in (:func:`study_cycle`)."""

    T: float  # period, s
    t0: float  # the first cycle's start, s
    source: str  # where T comes from
    waves: list  # [(label, start, end)] of the inflow waves, s into the cycle
    phases: dict | None  # a beating chamber's {phase: (start, end)} (hemosph.config.cardiac), else None


def study_cycle(scene: dict, outline) -> StudyCycle:
    """The study notebooks' cycle from a store's scene dict: a beating chamber's ``motion.period`` after
    ``motion.settle`` with its E and A filling phases as the waves; else the inlet's period from t0 = 0 with the
    waveform table's inflow waves (analysis.residence.inflow_waves); without a period (the synthetic duct) the
    flow-through time L / U."""
    from types import SimpleNamespace

    import numpy as np

    from analysis import residence
    from hemosph.config import cardiac

    inlet, motion = scene.get("inlet", {}), scene.get("motion", {})
    if str(motion.get("law", "none")) != "none":
        phases = {ph: (a, b) for ph, a, b in cardiac.phase_bounds(SimpleNamespace(**motion))}
        return StudyCycle(float(motion["period"]), float(motion.get("settle", 0.0)),
                          "motion.period after motion.settle",
                          [("E wave", *phases["e_wave"]), ("A wave", *phases["a_wave"])], phases)
    if float(inlet.get("period", 0.0) or 0.0) > 0:
        T, source = float(inlet["period"]), "inlet.period"
    else:
        T, source = float(np.ptp(np.asarray(outline)[:, 0])) / float(inlet.get("u_peak", 0.1) or 0.1), "L / U"
    return StudyCycle(T, 0.0, source, residence.inflow_waves(inlet, T), None)


def notebook_setup(name: str) -> Notebook:
    """The shared start of the study notebooks: environment switches, the output folder (created), the checkout
    root and pandas' display width; prints one line saying where it writes."""
    import os

    import pandas as pd

    import hemosph

    small = os.environ.get("HEMOSPH_NOTEBOOK_SMALL", "0") == "1"
    out = Path(os.environ.get("HEMOSPH_NOTEBOOK_OUT", "runs/notebooks")) / name
    out.mkdir(parents=True, exist_ok=True)
    pkg_root = Path(hemosph.__file__).resolve().parent.parent
    root = pkg_root if (pkg_root / "pyproject.toml").is_file() else Path.cwd()
    pd.set_option("display.width", 160)
    pd.set_option("display.max_columns", 20)
    print(f"small = {small}, writing below {out}")
    return Notebook(small, out, os.environ.get("HEMOSPH_NOTEBOOK_STORE"), root, time.perf_counter())


def lv_job(out: Path, cycles: int | None, dx: float | None, name: str = "lv_realistic", *,
           max_cycles: int | None = None) -> int:
    """Run an LV scene and write the report of its last cycle: ``lv_realistic`` (the rigid paper LV, cycles from
    t = 0 of its inlet's period) or ``lv_beating`` (the beating LV, cycles of its ``motion.period`` after
    ``motion.settle``).  With ``max_cycles`` the run stops at its periodic state (:mod:`hemosph.run.periodic`)
    or after ``max_cycles`` cycles; else it runs ``cycles`` cycles."""
    import hemosph
    from analysis.report import make_report

    if max_cycles is None and (cycles is None or cycles < 2):
        raise SystemExit("--cycles must be >= 2 (the periodicity check compares the last two cycles)")
    ov = {"tracking.select": "all", "tracking.interval": 0.01}
    if max_cycles is not None:
        ov["periodic.max_cycles"] = max_cycles
    if dx:
        ov["numerics.dx"] = dx
    scene = hemosph.load_scene(name, ov)
    t0_cycle, T = scene.cycle
    t_end = None if max_cycles is not None else t0_cycle + cycles * T
    run_dir = out / name
    if run_dir.exists():
        shutil.rmtree(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    how = (f"until periodic ({scene.periodic.min_cycles}-{max_cycles} cycles)" if max_cycles is not None
           else f"{cycles} cycles")
    print(f"main job: {scene.scene.description}, dx = {scene.numerics.dx * 1e3:g} mm, {how} of T = {T:g} s "
          f"-> {run_dir}")
    t0 = time.time()
    res = hemosph.simulate(scene, out=run_dir, t_end=t_end)
    n_cycles = int(round((res.t - t0_cycle) / T))
    if max_cycles is not None:
        print("periodic state: " + (f"cycle {res.periodic_cycle}" if res.periodic_cycle is not None
                                    else f"not reached in {max_cycles} cycles"))
    print(f"run: {res.steps} steps, {n_cycles} cycles, {res.n_fluid} fluid of {res.n_particles} particles, "
          f"{res.wall_s:.0f} s wall ({res.particle_steps_per_s / 1e6:.2f} M particle-steps/s)")
    study = Path(__file__).resolve().parents[2] / "validation" / "resolution" / "resolution.csv"  # a checkout's
    rep = make_report(run_dir, out / "report", cycle=n_cycles - 1,
                      uncertainty=study if name == "lv_beating" and study.is_file() else None)
    print(f"report: {rep.summary} ({time.time() - t0:.0f} s in all)")
    return 0


def cavity_job(out: Path, t_end: float, dx: float) -> int:
    """The lid-driven cavity at Re = 1000 with the Ghia comparison (the earlier main job)."""
    import hemosph
    from analysis import cavity as C
    from analysis import plots

    run_dir = out / "cavity"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    rep = out / "report"
    rep.mkdir(parents=True, exist_ok=True)
    scene = hemosph.load_scene("cavity", {"numerics.dx": dx, "output.frame_interval": 1.0})
    print(f"main job: lid-driven cavity, Re = {scene.lid.u * scene.geometry.length / scene.fluid.nu:.0f}, "
          f"dx = {scene.numerics.dx:.4g} m, to t = {t_end:g} s -> {run_dir}")
    t0 = time.time()
    res = hemosph.simulate(scene, out=run_dir, t_end=t_end)
    st = hemosph.open_store(run_dir)
    snap = st.snapshot(res.t)
    L, U = scene.geometry.length, scene.lid.u
    pu, pv = C.strip_profiles(snap, L, U, scene.numerics.dx)
    qu, qv = C.interp_profiles(snap, L, U, scene.h, scene.numerics.kernel)
    re = int(round(U * L / scene.fluid.nu))
    e1, e2 = C.errors_at_ghia(pu, pv, re), C.errors_at_ghia(qu, qv, re)
    C.centreline_figure({"SPH strip": (pu, pv), "SPH interpolation": (qu, qv)}, re, rep / "centrelines.png")
    plots.vector_map(snap, rep / "vectors.png", stride=2, title=f"cavity Re = {re}, t = {res.t:.1f} s")
    xc, yc, _ = C.primary_vortex_centre(snap, L, scene.h, scene.numerics.kernel, U=U)
    gx, gy = C.GHIA_VORTEX_CENTRE[re]
    md = f"""# Main job: lid-driven cavity, Re = {re}

Scene `cavity` with dx = {scene.numerics.dx:.5g} m ({res.n_fluid} fluid of {res.n_particles} particles),
run to t = {res.t:.3g} s in {res.steps} steps, {res.wall_s:.0f} s wall
({res.particle_steps_per_s / 1e6:.2f} M particle-steps/s). Store: `{run_dir}`.

| profile | RMS u / U | RMS v / U | max u / U | max v / U |
|---|---|---|---|---|
| strip (paper) | {e1['rms_u']:.4f} | {e1['rms_v']:.4f} | {e1['max_u']:.4f} | {e1['max_v']:.4f} |
| SPH interpolation | {e2['rms_u']:.4f} | {e2['rms_v']:.4f} | {e2['max_u']:.4f} | {e2['max_v']:.4f} |

Primary vortex centre ({xc:.3f}, {yc:.3f}) L; Ghia: ({gx:.4f}, {gy:.4f}) L.
A run this short is not yet steady at Re = 1000 (see validation/cavity/ for the full runs).

![centrelines](centrelines.png)
![vectors](vectors.png)
"""
    (rep / "summary.md").write_text(md)
    print(md)
    print(f"report: {rep}/summary.md ({time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
