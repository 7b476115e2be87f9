"""PySPH's lid-driven cavity on the speed-accuracy chart (issue 6), its errors computed by our own code.

    python benchmarks/pysph_cavity.py [--nx 40 60] [--tf 30] [--re 1000]   # install if missing, run, report
    python benchmarks/pysph_cavity.py --install-only
    python benchmarks/pysph_cavity.py --collect      # no runs: re-read the finished runs, rewrite the report

Every finished case found under benchmarks/results/pysph/ goes into the report, not only those just run.
    python benchmarks/pysph_cavity.py --force ...    # rerun cases whose output is already there

1. PySPH is installed with pip into its own virtual environment, benchmarks/.pysph-venv (gitignored), when it
   is missing (INSTALL below: the build dependencies first, then ``pip install --pre --no-build-isolation
   pysph``, which compiles from source for several minutes; the registry has only pre-releases, 1.0b2 newest).
   If that fails, benchmarks/results/pysph_cavity.md says why (the end of pip's output) and the script exits 0.
2. Each case runs PySPH's own example, ``pysph run cavity --re RE --nx N --tf T -d DIR`` (transport-velocity
   scheme, quintic spline, h = dx, c0 = 10 U, dt = 0.25 h / (c0 + U), an output file every 500 steps), serial,
   in benchmarks/results/pysph/re<RE>-nx<N>-tf<T>/ (gitignored bulk output), timed with time.perf_counter
   around the subprocess (wall: start-up and PySPH's first-run compilation included), with the subprocess's
   CPU time (user + system, ``resource.getrusage(RUSAGE_CHILDREN)``) beside it; PySPH's own "Run took"
   (the solve alone) is read from its .info file.
3. The output files are read with PySPH's ``pysph.solver.utils.load`` in the PySPH venv (a small helper
   subprocess, HELPER) and the fluid particles (x, y, u, v, m, rho) handed to analysis.cavity exactly as
   validation/cavity_ghia.py does for our runs: the strip of particles within dx/2 of each centreline
   (``strip_profiles``, closed with the wall values) and the Shepard-normalised SPH interpolation
   (``interp_profiles``, our cavity scene's kernel and h = h_factor dx at that dx), averaged over the output
   files of the last T_AVG time units, then ``errors_at_ghia`` (RMS over Ghia's 17 points, units of U).  The
   last file alone is reported too.  Particle-steps count every particle PySPH carries (fluid + solid), one
   per time step, as benchmarks/throughput.py counts ours.
4. benchmarks/results/pysph_cavity.csv (one row per case; rows of cases whose output is not on this machine
   are kept from the previous file) and pysph_cavity.md.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _machine import commit, cpu_name

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from analysis import cavity as C  # noqa: E402

VENV = HERE / ".pysph-venv"
VPY = VENV / "bin" / "python"
RES = HERE / "results"
BULK = RES / "pysph"
CSV = RES / "pysph_cavity.csv"
MD = RES / "pysph_cavity.md"
INSTALL_JSON = BULK / "install.json"
T_AVG = 5.0  # averaging window [L/U], as validation/cavity_ghia.py (T_AVG)
L, U = 1.0, 1.0  # PySPH's cavity example: L = 1, Umax = 1

_P = shlex.quote(str(VPY.relative_to(ROOT)))
INSTALL = [
    f"python3.11 -m venv {shlex.quote(str(VENV.relative_to(ROOT)))}",
    f"{_P} -m pip install --upgrade pip setuptools wheel",
    f"{_P} -m pip install cython numpy mako beaker pytools cyarray compyle",
    f"{_P} -m pip install --pre --no-build-isolation pysph",
]

FIELDS = ["date", "commit", "cpu", "pysph", "re", "nx", "dx", "tf", "t_end", "n_fluid", "n_solid", "n_particles",
          "steps", "dt", "wall_s", "cpu_s", "solve_s", "Mpps_solve", "Mpps_wall", "rms_u_strip", "rms_v_strip",
          "rms_u_interp", "rms_v_interp", "max_u_interp", "max_v_interp", "rms_u_last", "rms_v_last",
          "n_avg_files", "ke_rel_change_last_unit", "load_start", "load_end", "command"]

# Runs in the PySPH venv: loads every output file of a run directory with PySPH's own reader and writes the
# fluid arrays of the files at t >= t_last - window into one .npz; prints one JSON line per file.
HELPER = r"""
import json, sys
import numpy as np
from pysph.solver.utils import get_files, load
d, out, window = sys.argv[1], sys.argv[2], float(sys.argv[3])
files = get_files(d, fname="cavity")
meta, data = [], []
for f in files:
    r = load(f)
    sd, arrs = r["solver_data"], r["arrays"]
    fl = arrs["fluid"]
    # copies: fl.get() gives views of PySPH's own buffers, freed with the array on the next load
    cols = {p: np.array(fl.get(p), dtype=float, copy=True) for p in ("x", "y", "u", "v", "m", "rho")}
    ke = 0.5 * float(np.sum(cols["m"] * (cols["u"] ** 2 + cols["v"] ** 2)))
    meta.append({"file": f, "t": float(sd["t"]), "count": int(sd["count"]), "dt": float(sd["dt"]), "ke": ke,
                 "n": {k: int(a.get_number_of_particles()) for k, a in arrs.items()}})
    data.append(cols)
t_last = meta[-1]["t"]
keep = {}
for k, (m, cols) in enumerate(zip(meta, data)):
    if m["t"] >= t_last - window - 1e-9:
        m["kept"] = True
        keep.update({f"{k}_{p}": v for p, v in cols.items()})
np.savez(out, **keep)
print(json.dumps(meta))
"""


def _sh(cmd: str, log, env=None) -> int:
    log.write(f"$ {cmd}\n")
    log.flush()
    return subprocess.run(cmd, shell=True, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env).returncode


def pysph_version() -> str | None:
    if not VPY.exists():
        return None
    r = subprocess.run([str(VPY), "-c", "import pysph; print(pysph.__version__)"], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else None


def ensure_pysph() -> tuple[str | None, dict]:
    """PySPH's version and the install record; installs it when missing.  (None, record) when it fails."""
    ver = pysph_version()
    if ver:
        rec = json.loads(INSTALL_JSON.read_text()) if INSTALL_JSON.exists() else {"commands": INSTALL}
        rec.setdefault("version", ver)
        return ver, rec
    BULK.mkdir(parents=True, exist_ok=True)
    logf = BULK / "install.log"
    t0 = time.perf_counter()
    rec = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commands": INSTALL, "log": str(logf)}
    with logf.open("w") as log:
        for cmd in INSTALL:
            rc = _sh(cmd, log)
            if rc:
                rec.update(failed=cmd, rc=rc, seconds=round(time.perf_counter() - t0),
                           error="".join(logf.read_text().splitlines(keepends=True)[-40:]))
                return None, rec
        _sh(f"{_P} -m pip freeze", log)
    rec["seconds"] = round(time.perf_counter() - t0)
    ver = pysph_version()
    if not ver:
        rec.update(failed="import pysph", error="the install finished but `import pysph` fails in the venv")
        return None, rec
    rec["version"] = ver
    INSTALL_JSON.write_text(json.dumps(rec, indent=1))
    return ver, rec


def case_dir(re: float, nx: int, tf: float) -> Path:
    return BULK / f"re{re:g}-nx{nx}-tf{tf:g}"


def run_case(re: float, nx: int, tf: float, version: str, force: bool = False) -> Path:
    out = case_dir(re, nx, tf)
    info = out / "run.json"
    if info.exists() and json.loads(info.read_text()).get("rc") == 0 and not force:
        print(f"[nx={nx} tf={tf:g}] already run, reusing {out} (--force to rerun)")
        return out
    out.mkdir(parents=True, exist_ok=True)
    for f in out.iterdir():
        if f.is_file():
            f.unlink()
    cmd = [str(VENV / "bin" / "pysph"), "run", "cavity", "--re", f"{re:g}", "--nx", str(nx), "--tf", f"{tf:g}",
           "-d", str(out)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    shown = " ".join(shlex.quote(str(Path(c).relative_to(ROOT))) if c.startswith(str(ROOT)) else c for c in cmd)
    print(f"[nx={nx} tf={tf:g}] {shown}", flush=True)
    load0 = os.getloadavg()
    start = datetime.datetime.now().isoformat(timespec="seconds")
    t0 = time.perf_counter()
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with (out / "run.log").open("w") as log:
        rc = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env).returncode
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the run's CPU time (user + system): steadier under load
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    load1 = os.getloadavg()
    rec = {"command": shown, "rc": rc, "wall_s": wall, "cpu_s": cpu, "date": start, "load_start": load0,
           "load_end": load1,
           "pysph": version, "commit": commit(), "cpu": cpu_name(), "nproc": os.cpu_count(), "re": re, "nx": nx,
           "tf": tf, "nice": os.nice(0)}
    info.write_text(json.dumps(rec, indent=1))
    print(f"[nx={nx} tf={tf:g}] rc {rc}, {wall:.0f} s wall, load {load0[0]:.1f} -> {load1[0]:.1f}", flush=True)
    return out


def read_outputs(out: Path) -> tuple[list[dict], dict[int, pd.DataFrame]]:
    """Per-file metadata of a run and the fluid snapshots (as our snapshots) of its last T_AVG time units."""
    with tempfile.TemporaryDirectory() as tmp:
        npz = Path(tmp) / "fluid.npz"
        r = subprocess.run([str(VPY), "-c", HELPER, str(out), str(npz), str(T_AVG)], capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"reading {out} with pysph.solver.utils.load failed:\n{r.stderr[-3000:]}")
        meta = json.loads(r.stdout.strip().splitlines()[-1])
        z = np.load(npz)
        snaps = {}
        for k, m in enumerate(meta):
            if m.get("kept"):
                cols = {p: z[f"{k}_{p}"] for p in ("x", "y", "u", "v", "m", "rho")}
                snaps[k] = pd.DataFrame({"kind": "fluid", **cols})
    return meta, snaps


def centreline_errors(snaps: list[pd.DataFrame], re: int, dx: float, h: float, kernel: str) -> tuple[dict, dict]:
    """Errors at Ghia's points of the strip and interpolated profiles averaged over ``snaps``: the same
    analysis.cavity.averaged_profiles that validation/cavity_ghia.py and the sweeps apply to our stores."""
    prof = C.averaged_profiles(snaps, L, U, dx, h=h, kernel=kernel)
    return C.errors_at_ghia(*prof["strip"], re), C.errors_at_ghia(*prof["interp"], re)


def analyse(out: Path) -> dict:
    import hemosph

    rec = json.loads((out / "run.json").read_text())
    if rec["rc"] != 0:
        raise RuntimeError(f"{out}: pysph exited with {rec['rc']} (see {out / 'run.log'})")
    re, nx = int(rec["re"]), int(rec["nx"])
    dx = L / nx
    scene = hemosph.load_scene("cavity", {"numerics.dx": dx})
    h, kern = scene.h, scene.numerics.kernel
    meta, snaps = read_outputs(out)
    last = meta[-1]
    keys = sorted(snaps)
    strip, interp = centreline_errors([snaps[k] for k in keys], re, dx, h, kern)
    _, last_only = centreline_errors([snaps[keys[-1]]], re, dx, h, kern)
    t = np.array([m["t"] for m in meta])
    ke = np.array([m["ke"] for m in meta])
    ke_prev = float(np.interp(t[-1] - 1.0, t, ke))
    infos = sorted(out.glob("*.info"))
    solve = json.loads(infos[0].read_text()).get("cpu_time") if infos else None
    n = last["n"]
    npart = sum(n.values())
    steps = int(last["count"])
    return {
        "date": rec["date"], "commit": rec["commit"], "cpu": rec["cpu"], "pysph": rec["pysph"], "re": re, "nx": nx,
        "dx": f"1/{nx}", "tf": rec["tf"], "t_end": round(last["t"], 4), "n_fluid": n.get("fluid"),
        "n_solid": n.get("solid"), "n_particles": npart, "steps": steps, "dt": last["dt"],
        "wall_s": round(rec["wall_s"], 1), "cpu_s": round(rec["cpu_s"], 1) if rec.get("cpu_s") else None,
        "solve_s": round(solve, 1) if solve else None,
        "Mpps_solve": round(npart * steps / solve / 1e6, 4) if solve else None,
        "Mpps_wall": round(npart * steps / rec["wall_s"] / 1e6, 4),
        "rms_u_strip": strip["rms_u"], "rms_v_strip": strip["rms_v"],
        "rms_u_interp": interp["rms_u"], "rms_v_interp": interp["rms_v"],
        "max_u_interp": interp["max_u"], "max_v_interp": interp["max_v"],
        "rms_u_last": last_only["rms_u"], "rms_v_last": last_only["rms_v"], "n_avg_files": len(keys),
        "ke_rel_change_last_unit": abs(ke[-1] - ke_prev) / ke[-1] if ke[-1] else float("nan"),
        "load_start": " ".join(f"{v:.2f}" for v in rec["load_start"]),
        "load_end": " ".join(f"{v:.2f}" for v in rec["load_end"]), "command": rec["command"],
    }


def _key(r) -> tuple:
    return (float(r["re"]), int(r["nx"]), float(r["tf"]))


def write_csv(rows: list[dict]) -> list[dict]:
    """Merge ``rows`` into the CSV (a case's new row replaces its old one); returns every row, marked kept."""
    have = {_key(r) for r in rows}
    old = []
    if CSV.exists():
        with CSV.open() as fh:
            old = [dict(r, kept=True) for r in csv.DictReader(fh) if _key(r) not in have]
    allrows = sorted(old + rows, key=_key)
    with CSV.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in allrows:
            w.writerow({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in r.items()})
    return allrows


def _f(v, spec):
    try:
        return format(float(v), spec)
    except (TypeError, ValueError):
        return "-"


def write_md(version, install: dict, rows: list[dict], argv: list[str], failure: str | None = None) -> None:
    lines = ["# PySPH's lid-driven cavity against Ghia et al. (1982)", "",
             f"Made by `python benchmarks/pysph_cavity.py {' '.join(argv)}` on "
             f"{datetime.datetime.now().isoformat(timespec='minutes')} (commit {commit()}), {cpu_name()}, "
             f"{os.cpu_count()} cores.", ""]
    if failure:
        lines += ["**PySPH could not be installed here, so it is not on the chart.**", "",
                  f"Failed step: `{install.get('failed')}` (exit {install.get('rc')}), after "
                  f"{install.get('seconds', '?')} s. The end of its output:", "", "```",
                  str(install.get("error", "")).rstrip(), "```", ""]
    else:
        secs = install.get("seconds")
        lines += [f"PySPH {version}, installed with pip into its own virtual environment (benchmarks/.pysph-venv)"
                  + (f" in {secs / 60:.1f} min (build from source)" if secs else "") + " by:", "", "```",
                  *install.get("commands", INSTALL), "```", ""]
    lines += [
        "Each case is PySPH's own example, `pysph run cavity --re RE --nx N --tf T -d DIR` (transport-velocity",
        "scheme, quintic spline, h = dx, c0 = 10 U, fixed dt = 0.25 h / (c0 + U), serial, OMP_NUM_THREADS=1).",
        "Its output files are read with `pysph.solver.utils.load`, and the centreline errors computed by our own",
        "code (analysis.cavity) as validation/cavity_ghia.py does for our runs: RMS over Ghia's 17 points per",
        f"centreline (walls included), units of U, of the profiles averaged over the output files of the last "
        f"{T_AVG:g} L/U",
        "(one file every 500 steps); strip = particles within dx/2 of the centreline, interp = Shepard-normalised",
        "SPH interpolation with our cavity scene's kernel and h at that dx; last = the last file alone (interp).",
        "Particle-steps count every particle (fluid + solid) once per time step. Wall time is time.perf_counter",
        "around the subprocess (start-up included); solve is PySPH's own \"Run took\" (the time loop alone).",
        "PySPH compiles the example's equations on its first run (about 40 s here, under load) and caches them in",
        "~/.pysph/source; a wall time a few seconds above solve means the cache was already warm.", "",
        "**Timings are loaded**: this machine's 2 cores are shared with other developers' jobs, and the runs",
        "were started under `nice -n 19`; the 1/5/15-minute load averages at the start and end of each run are",
        "in the table. Compare them only with our own runs measured in the same session.", "",
        "| Re | dx | T | steps | particles (fluid) | wall s | solve s | Mpps solve / wall | RMS u / v strip "
        "| RMS u / v interp | RMS u / v last | dKE/KE last unit | load start / end | date |",
        "|" + "---|" * 14,
    ]
    for r in rows:
        kept = " (kept)" if r.get("kept") else ""
        lines.append(
            f"| {r['re']} | {r['dx']}{kept} | {_f(r['t_end'], '.4g')} | {r['steps']} | {r['n_particles']} "
            f"({r['n_fluid']}) | {_f(r['wall_s'], '.0f')} | {_f(r['solve_s'], '.0f')} "
            f"| {_f(r['Mpps_solve'], '.3f')} / {_f(r['Mpps_wall'], '.3f')} "
            f"| {_f(r['rms_u_strip'], '.4f')} / {_f(r['rms_v_strip'], '.4f')} "
            f"| {_f(r['rms_u_interp'], '.4f')} / {_f(r['rms_v_interp'], '.4f')} "
            f"| {_f(r['rms_u_last'], '.4f')} / {_f(r['rms_v_last'], '.4f')} "
            f"| {_f(r['ke_rel_change_last_unit'], '.1e')} "
            f"| {r['load_start']} / {r['load_end']} | {r['date']} |")
    if not rows:
        lines.append("| (no finished case) |" + " |" * 13)
    lines += ["", "Commands of the runs: the `command` column of pysph_cavity.csv; their bulk output (gitignored) is",
              "under benchmarks/results/pysph/. Rows marked (kept) come from the previous CSV (their output is not",
              "on the machine that made this file)."]
    MD.write_text("\n".join(lines) + "\n")


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nx", type=int, nargs="+", default=[40], help="particles along the side (dx = 1/nx)")
    ap.add_argument("--tf", type=float, default=30.0, help="end time [L/U]")
    ap.add_argument("--re", type=float, default=1000.0)
    ap.add_argument("--install-only", action="store_true")
    ap.add_argument("--collect", action="store_true", help="run nothing: analyse the finished runs found")
    ap.add_argument("--force", action="store_true", help="rerun cases whose output is already there")
    a = ap.parse_args(argv)
    RES.mkdir(parents=True, exist_ok=True)
    version, install = ensure_pysph()
    if version is None:
        print(f"PySPH could not be installed ({install.get('failed')}); see {MD}", file=sys.stderr)
        old = []
        if CSV.exists():
            with CSV.open() as fh:
                old = [dict(r, kept=True) for r in csv.DictReader(fh)]
        write_md(None, install, old, argv, failure="install")
        return 0
    print(f"PySPH {version} in {VENV}")
    if a.install_only:
        return 0
    ran = [] if a.collect else [run_case(a.re, nx, a.tf, version, a.force) for nx in a.nx]
    # every finished case on this machine is (re-)analysed, so the report never marks a local one (kept)
    dirs = sorted(set(ran) | {p for p in BULK.glob("re*-nx*-tf*") if (p / "run.json").exists()},
                  key=lambda p: _key(json.loads((p / "run.json").read_text())))
    rows = []
    for d in dirs:
        try:
            rows.append(analyse(d))
        except Exception as e:  # a failed case is reported and the others still go on
            import traceback

            traceback.print_exc()
            print(f"[{d.name}] not analysed: {e}", file=sys.stderr)
    allrows = write_csv(rows)
    write_md(version, install, allrows, argv)
    for r in rows:
        print(f"nx={r['nx']} T={r['t_end']}: {r['steps']} steps, {r['n_particles']} particles, {r['wall_s']} s wall "
              f"({r['solve_s']} s solve), {r['Mpps_solve']} Mpps; RMS u/v interp {r['rms_u_interp']:.4f} / "
              f"{r['rms_v_interp']:.4f}, strip {r['rms_u_strip']:.4f} / {r['rms_v_strip']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
