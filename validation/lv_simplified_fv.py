"""Finite-volume (OpenFOAM pimpleFoam) reference for the simplified left ventricle (geometries/lv_simplified.toml).

Usage::

    python validation/lv_simplified_fv.py                          # N = 50 and 100 cells across, to t = 0.6 s
    python validation/lv_simplified_fv.py --cells 50 100 --t-end 0.6 --out runs/fv
    python validation/lv_simplified_fv.py --skip-run               # resample/report from finished runs only
    python validation/lv_simplified_fv.py --cells 200 400 --skip-run --fields-only   # only the grids
    python validation/lv_simplified_fv.py --cells 10 --t-end 0.01 --out /tmp/fv --results /tmp/fv  # smoke test

OpenFOAM is not installed by this script (Debian: ``apt-get install -y openfoam``, v1912; the binaries are in
/usr/bin and the etc/ files in /usr/share/openfoam, whose etc/bashrc is sourced).  Without it the script
prints a message and exits with code 2.

For each mesh N (square cells, dx = W / N, one cell thick with empty front/back) it writes a case directory
``{out}/lv_simplified-{N}`` (blockMesh with one block per top-edge segment, so the inlet/wall/outlet cuts at
x = 0.02 and 0.03 m are mesh lines), runs ``blockMesh``, ``checkMesh``, ``pimpleFoam`` and
``postProcess -func writeCellCentres -time 0``, and samples u, v along the lines of
:data:`analysis.fv_compare.LINES` at t = 0.3 and 0.6 s by bilinear interpolation of the cell-centre field
(extended by the boundary-face values: zero on walls, the patch values on inlet/outlet).  Output in
``--results`` (default validation/lv_simplified/):

* ``fv_N{N}_t{t}.csv``: line, s, x, y, u, v (m, m/s)
* ``fv_field_N{N}_t{t}.npz``: the same bilinear field on a regular 0.25 mm grid over the whole domain
  (:func:`analysis.fv_compare.write_field`), for comparisons at the SPH particles themselves
* ``fv_mesh_check.csv``, ``fv_mesh_t{t}.png``: every coarser mesh against the finest (two or more meshes)
* ``fv_summary.md``: set-up, commands, version, wall times, outlet reverse flow, mesh check.

Boundary conditions: inlet ``uniformFixedValue`` with a table of U(t) every 0.005 s (no compiler needed),
p zeroGradient; walls noSlip; outlet ``totalPressure`` p0 = 0 with ``pressureInletOutletVelocity`` (see
``outlet_bcs`` for the reasoning; ``--outlet-bc fixedValue`` gives p = 0 static instead).  Kinematic
pressure p/rho is converted to Pa (x rho) where reported.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import fv_compare as fvc

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "geometries" / "lv_simplified.toml"
RESULTS = ROOT / "validation" / "lv_simplified"
RUNS = ROOT / "runs" / "fv"
TABLE_DT = 0.005  # s, sampling of the inlet waveform table
MAX_CO = 0.5
SAMPLE_DS = 2.5e-4  # m, spacing of the sampled points along each line

HEADER = """/*--------------------------------*- C++ -*----------------------------------*\\
  written by validation/lv_simplified_fv.py
\\*---------------------------------------------------------------------------*/
FoamFile
{{
    version     2.0;
    format      ascii;
    class       {cls};
    location    "{loc}";
    object      {obj};
}}
"""

BASHRC_CANDIDATES = [
    "/usr/share/openfoam/etc/bashrc",
    "/usr/lib/openfoam/openfoam*/etc/bashrc",
    "/opt/openfoam*/etc/bashrc",
    "/opt/OpenFOAM/OpenFOAM-*/etc/bashrc",
    "/usr/lib/openfoam*/etc/bashrc",
]


# ---------------------------------------------------------------------------------------------- case values
def load_case(path: Path = SCENE) -> dict:
    """The values of the FV case, read from the scene TOML."""
    with open(path, "rb") as f:
        sc = tomllib.load(f)
    pts = np.asarray(sc["geometry"]["outline"], float)
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    inlet = np.asarray(sc["inlet"]["segment"], float)
    outlet = np.asarray(sc["outlet"]["segment"], float)
    for name, seg in (("inlet", inlet), ("outlet", outlet)):
        if not np.allclose(seg[:, 1], y1):
            raise ValueError(f"{name} segment {seg.tolist()} is not on the top edge y = {y1}")
    if sc["inlet"].get("profile", "uniform") != "uniform" or sc["inlet"].get("waveform") != "parabolic":
        raise ValueError("only the uniform profile with the parabolic waveform is implemented")
    rho = float(sc["fluid"]["rho0"])
    nu = float(sc["fluid"]["nu"])
    return {
        "name": sc["scene"]["name"], "x0": float(x0), "x1": float(x1), "y0": float(y0), "y1": float(y1),
        "inlet": tuple(sorted(inlet[:, 0])), "outlet": tuple(sorted(outlet[:, 0])),
        "u_peak": float(sc["inlet"]["u_peak"]), "period": float(sc["inlet"]["period"]),
        "rho": rho, "nu": nu, "mu": nu * rho, "p_out": float(sc["outlet"].get("pressure", 0.0)),
        "t_end": float(sc["run"]["t_end"]),
    }


def inlet_speed(t, u_peak: float, period: float):
    """U(t) = u_peak (1 - ((t' - T/2) / (T/2))^2), t' = t mod T."""
    tp = np.mod(t, period)
    return u_peak * (1.0 - ((tp - period / 2) / (period / 2)) ** 2)


# ---------------------------------------------------------------------------------------------- OpenFOAM
def find_openfoam() -> dict | None:
    """Environment in which the OpenFOAM v1912-style tools run, or None when OpenFOAM is not installed.

    An already set-up shell (pimpleFoam on PATH and WM_PROJECT_DIR set) is used as is; otherwise the first
    etc/bashrc found is sourced in bash and its environment captured.
    """
    if shutil.which("pimpleFoam") and os.environ.get("WM_PROJECT_DIR"):
        return dict(os.environ)
    for pat in BASHRC_CANDIDATES:
        for rc in sorted(glob.glob(pat)):
            try:
                out = subprocess.run(["bash", "-c", f"source '{rc}' >/dev/null 2>&1; env -0"],
                                     capture_output=True, timeout=60, check=False).stdout
            except (OSError, subprocess.TimeoutExpired):
                continue
            env = dict(kv.split("=", 1) for kv in out.decode(errors="replace").split("\0") if "=" in kv)
            if shutil.which("pimpleFoam", path=env.get("PATH")) and env.get("WM_PROJECT_DIR"):
                env["FOAM_BASHRC"] = rc
                return env
    return None


def openfoam_version(env: dict) -> str:
    v = env.get("WM_PROJECT_VERSION", "?")
    try:
        deb = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", "openfoam"], capture_output=True,
                             text=True, check=False).stdout.strip()
    except OSError:
        deb = ""
    return f"OpenFOAM {v}" + (f" (Debian package openfoam {deb})" if deb else "")


def run_tool(args: list[str], case: Path, env: dict, log: str) -> float:
    """Run one OpenFOAM tool on ``case`` with output to ``case/log``; returns the wall time (s)."""
    t0 = time.perf_counter()
    with open(case / log, "w") as f:
        rc = subprocess.run([*args, "-case", str(case)], env=env, stdout=f, stderr=subprocess.STDOUT,
                            check=False).returncode
    wall = time.perf_counter() - t0
    if rc != 0:
        tail = (case / log).read_text(errors="replace").splitlines()[-30:]
        raise RuntimeError(f"{' '.join(args)} failed (rc {rc}) in {case}:\n" + "\n".join(tail))
    return wall


# ---------------------------------------------------------------------------------------------- case files
def _write(case: Path, rel: str, cls: str, body: str) -> None:
    p = case / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(HEADER.format(cls=cls, loc=p.parent.name, obj=p.name) + body + "\n// " + "*" * 73 + " //\n")


def mesh_blocks(c: dict, N: int) -> tuple[float, list[tuple[float, float, int, str]], int]:
    """dx, the top-edge segments (xa, xb, cells, patch) and the cells over the height for ``N`` cells across."""
    W, H = c["x1"] - c["x0"], c["y1"] - c["y0"]
    dx = W / N
    cuts = sorted({c["x0"], c["x1"], *c["inlet"], *c["outlet"]})
    segs = []
    for xa, xb in zip(cuts[:-1], cuts[1:]):
        n = (xb - xa) / dx
        if abs(n - round(n)) > 1e-6:
            raise ValueError(f"N = {N}: segment [{xa}, {xb}] is not a whole number of cells ({n:.3f})")
        xm = 0.5 * (xa + xb)
        patch = ("inlet" if c["inlet"][0] <= xm <= c["inlet"][1]
                 else "outlet" if c["outlet"][0] <= xm <= c["outlet"][1] else "wall")
        segs.append((xa, xb, int(round(n)), patch))
    ny = H / dx
    if abs(ny - round(ny)) > 1e-6:
        raise ValueError(f"N = {N}: the height is not a whole number of cells ({ny:.3f})")
    return dx, segs, int(round(ny))


def outlet_bcs(kind: str) -> tuple[str, str]:
    """(p, U) entries of the outlet patch.

    Default ``totalPressure``: p0 = 0 with ``pressureInletOutletVelocity``.  Where fluid leaves (phi > 0)
    the static pressure is p0 = 0 gauge and U is zero-gradient -- the stated outlet condition.  Where it comes
    back in (the deceleration phase draws fluid back through the always-open outlet, locally ~0.8 m/s) it
    enters from a reservoir at rest at 0 gauge: static p = -|U|^2 / 2 and only the normal velocity component
    is taken from the interior (the tangential one is zero).  This is the usual, stable open-boundary pair for
    backflow: the inflow has to pay its kinetic energy, so it cannot run away, whereas a fixed p = 0 with a
    zero-gradient inflow feeds energy in without bound, and inletOutlet (U = 0 on inflow) would block the
    reverse flow the case is about.  ``fixedValue`` keeps pressureInletOutletVelocity but fixes the static
    p = 0 everywhere on the outlet (for a sensitivity check).
    """
    if kind == "totalPressure":
        p = ("        type            totalPressure;\n        p0              uniform 0;\n"
             "        value           uniform 0;")
    elif kind == "fixedValue":
        p = "        type            fixedValue;\n        value           uniform 0;"
    else:
        raise ValueError(f"unknown outlet BC {kind!r}")
    u = "        type            pressureInletOutletVelocity;\n        value           uniform (0 0 0);"
    return p, u


def write_case(case: Path, c: dict, N: int, t_end: float, outlet_bc: str = "totalPressure") -> dict:
    """Write the OpenFOAM case for ``N`` cells across the width; returns the mesh description."""
    if case.exists():
        shutil.rmtree(case)
    case.mkdir(parents=True)
    dx, segs, ny = mesh_blocks(c, N)
    dz = dx
    xs = [segs[0][0]] + [s[1] for s in segs]
    nx = len(xs)
    # vertex index: bottom row k (z=0) -> k, top row -> nx + k; the z = dz copies + 2 nx
    verts = [(x, c["y0"], 0.0) for x in xs] + [(x, c["y1"], 0.0) for x in xs]
    verts += [(x, y, dz) for x, y, _ in verts]
    b, t, Z = 0, nx, 2 * nx
    vtx = "\n".join(f"    ({x:.10g} {y:.10g} {z:.10g})  // {i}" for i, (x, y, z) in enumerate(verts))
    blocks, faces = [], {"inlet": [], "outlet": [], "wall": [], "frontAndBack": []}
    for k, (_, _, n, patch) in enumerate(segs):
        v = (b + k, b + k + 1, t + k + 1, t + k)
        blocks.append(f"    hex ({v[0]} {v[1]} {v[2]} {v[3]} {v[0] + Z} {v[1] + Z} {v[2] + Z} {v[3] + Z}) "
                      f"({n} {ny} 1) simpleGrading (1 1 1)")
        faces[patch].append(f"({t + k} {t + k + Z} {t + k + 1 + Z} {t + k + 1})")  # top
        faces["wall"].append(f"({b + k} {b + k + 1} {b + k + 1 + Z} {b + k + Z})")  # bottom
        faces["frontAndBack"] += [f"({v[0]} {v[3]} {v[2]} {v[1]})", f"({v[0] + Z} {v[1] + Z} {v[2] + Z} {v[3] + Z})"]
    faces["wall"].append(f"({b} {b + Z} {t + Z} {t})")  # left
    faces["wall"].append(f"({b + nx - 1} {t + nx - 1} {t + nx - 1 + Z} {b + nx - 1 + Z})")  # right
    ptype = {"inlet": "patch", "outlet": "patch", "wall": "wall", "frontAndBack": "empty"}
    bnd = "\n".join(f"    {name}\n    {{\n        type {ptype[name]};\n        faces\n        (\n"
                    + "\n".join(f"            {f}" for f in fl) + "\n        );\n    }" for name, fl in faces.items())
    _write(case, "system/blockMeshDict", "dictionary",
           f"convertToMeters 1;\n\nvertices\n(\n{vtx}\n);\n\nblocks\n(\n" + "\n".join(blocks)
           + f"\n);\n\nedges\n(\n);\n\nboundary\n(\n{bnd}\n);\n\nmergePatchPairs\n(\n);\n")

    write_interval = 0.3 if t_end >= 0.3 - 1e-12 else t_end
    max_dt = min(1e-3, t_end / 10)
    _write(case, "system/controlDict", "dictionary", f"""
application     pimpleFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {t_end:.10g};
deltaT          {min(1e-5, max_dt):.10g};
writeControl    adjustableRunTime;
writeInterval   {write_interval:.10g};
purgeWrite      0;
writeFormat     ascii;
writePrecision  10;
writeCompression off;
timeFormat      general;
timePrecision   8;
runTimeModifiable false;
adjustTimeStep  yes;
maxCo           {MAX_CO};
maxDeltaT       {max_dt:.10g};
""")
    _write(case, "system/fvSchemes", "dictionary", """
ddtSchemes      { default backward; }
gradSchemes     { default Gauss linear; }
divSchemes
{
    default         none;
    div(phi,U)      Gauss linearUpwind grad(U);
    div((nuEff*dev2(T(grad(U))))) Gauss linear;
}
laplacianSchemes { default Gauss linear corrected; }
interpolationSchemes { default linear; }
snGradSchemes   { default corrected; }
""")
    _write(case, "system/fvSolution", "dictionary", """
solvers
{
    p
    {
        solver          GAMG;
        smoother        GaussSeidel;
        tolerance       1e-7;
        relTol          0.01;
    }
    pFinal
    {
        $p;
        relTol          0;
    }
    "(U|UFinal)"
    {
        solver          smoothSolver;
        smoother        symGaussSeidel;
        tolerance       1e-8;
        relTol          0;
    }
}

PIMPLE
{
    momentumPredictor yes;
    nOuterCorrectors 1;
    nCorrectors     2;
    nNonOrthogonalCorrectors 0;
}
""")
    _write(case, "constant/transportProperties", "dictionary",
           f"transportModel  Newtonian;\n\nnu              [0 2 -1 0 0 0 0] {c['nu']:.12g};\n")
    _write(case, "constant/turbulenceProperties", "dictionary", "simulationType  laminar;\n")

    tt = np.arange(0.0, t_end + 2 * TABLE_DT, TABLE_DT)
    table = "\n".join(f"            ({ti:.6g} (0 {-inlet_speed(ti, c['u_peak'], c['period']):.10g} 0))" for ti in tt)
    p_out, u_out = outlet_bcs(outlet_bc)
    _write(case, "0/U", "volVectorField", f"""
dimensions      [0 1 -1 0 0 0 0];

internalField   uniform (0 0 0);

boundaryField
{{
    inlet
    {{
        // U(t) = -u_peak (1 - ((t' - T/2)/(T/2))^2) e_y, t' = t mod T, tabulated every {TABLE_DT} s
        type            uniformFixedValue;
        uniformValue    table
        (
{table}
        );
    }}
    wall
    {{
        type            noSlip;
    }}
    outlet
    {{
{u_out}
    }}
    frontAndBack
    {{
        type            empty;
    }}
}}
""")
    _write(case, "0/p", "volScalarField", f"""
dimensions      [0 2 -2 0 0 0 0];   // kinematic pressure p/rho, m^2/s^2

internalField   uniform 0;

boundaryField
{{
    inlet
    {{
        type            zeroGradient;
    }}
    wall
    {{
        type            zeroGradient;
    }}
    outlet
    {{
        // outlet BC: see outlet_bcs() in validation/lv_simplified_fv.py ({outlet_bc})
{p_out}
    }}
    frontAndBack
    {{
        type            empty;
    }}
}}
""")
    return {"N": N, "dx": dx, "dz": dz, "nx": N, "ny": ny, "cells": N * ny,
            "blocks": [[xa, xb, n, patch] for xa, xb, n, patch in segs]}


# ---------------------------------------------------------------------------------------------- reading
def _numbers(s: str) -> np.ndarray:
    return np.array(s.replace("(", " ").replace(")", " ").split(), dtype=float)


def _parse_value(text: str, pos: int, ncomp: int):
    """Parse ``uniform X`` or ``nonuniform List<T> n (...)`` starting at ``pos``; returns (kind, array)."""
    end = text.index(";", pos)
    s = text[pos:end].strip()
    if s.startswith("uniform"):
        return "uniform", _numbers(s[len("uniform"):]).reshape(ncomp)
    if s.startswith("nonuniform"):
        body = s.split(">", 1)[1] if ">" in s else s[len("nonuniform"):]
        nums = _numbers(body)
        n = int(nums[0]) if nums.size else 0
        return "nonuniform", nums[1:1 + n * ncomp].reshape(n, ncomp) if ncomp > 1 else nums[1:1 + n]
    raise ValueError(f"cannot parse field value {s[:60]!r}")


def read_internal(path: Path, ncomp: int) -> np.ndarray:
    text = path.read_text()
    pos = text.index("internalField") + len("internalField")
    return _parse_value(text, pos, ncomp)[1]


def read_patches(path: Path, ncomp: int) -> dict[str, tuple[str, np.ndarray | None]]:
    """patch -> (type, value or None) of the boundaryField of an ASCII OpenFOAM field file."""
    text = path.read_text()
    i = text.index("{", text.index("boundaryField"))
    out = {}
    pat = re.compile(r"\s*([A-Za-z_][\w.]*)\s*\{")
    j = i + 1
    while True:
        m = pat.match(text, j)
        if not m:
            break
        name, start = m.group(1), m.end()
        depth, k = 1, start
        while depth:
            ch = text[k]
            depth += (ch == "{") - (ch == "}")
            k += 1
        block = text[start:k - 1]
        tm = re.search(r"(?m)^\s*type\s+(\w+)\s*;", block)
        vm = re.search(r"(?m)^\s*value\s+", block)
        val = _parse_value(block, vm.end(), ncomp) if vm else None
        out[name] = (tm.group(1) if tm else "?", val)
        j = k
    return out


def time_dirs(case: Path) -> dict[float, Path]:
    out = {}
    for p in case.iterdir():
        try:
            out[float(p.name)] = p
        except ValueError:
            pass
    return out


def time_dir(case: Path, t: float) -> Path:
    for tv, p in time_dirs(case).items():
        if abs(tv - t) < 1e-6:
            return p
    raise FileNotFoundError(f"no time directory {t} in {case}")


class FVField:
    """Cell-centre velocity on the structured mesh extended by boundary-face values, for bilinear sampling."""

    def __init__(self, case: Path, t: float, c: dict, mesh: dict):
        tdir = time_dir(case, t)
        cc = read_internal(case / "0" / "C", 3)
        cpatch = read_patches(case / "0" / "C", 3)
        U = read_internal(tdir / "U", 3)
        upatch = read_patches(tdir / "U", 3)
        dx, nx, ny = mesh["dx"], mesh["nx"], mesh["ny"]
        x0, y0 = c["x0"], c["y0"]
        self.xn = np.concatenate([[x0], x0 + (np.arange(nx) + 0.5) * dx, [c["x1"]]])
        self.yn = np.concatenate([[y0], y0 + (np.arange(ny) + 0.5) * dx, [c["y1"]]])
        G = np.zeros((nx + 2, ny + 2, 2))
        filled = np.zeros((nx + 2, ny + 2), bool)

        def index(xy):  # nearest grid node (np.rint would round the half-integer boundary indices to even)
            ix = np.abs(xy[:, :1] - self.xn[None, :]).argmin(axis=1)
            iy = np.abs(xy[:, 1:2] - self.yn[None, :]).argmin(axis=1)
            if (np.abs(self.xn[ix] - xy[:, 0]).max() > 1e-3 * dx) or (np.abs(self.yn[iy] - xy[:, 1]).max() > 1e-3 * dx):
                raise RuntimeError("a cell or face centre is off the structured grid")
            return ix, iy

        ix, iy = index(cc)
        if cc.shape[0] != nx * ny or filled[ix, iy].any():
            raise RuntimeError("cell centres do not form the expected structured grid")
        G[ix, iy] = U[:, :2]
        filled[ix, iy] = True
        if not filled[1:-1, 1:-1].all():
            raise RuntimeError("cell centres do not cover the structured grid")
        for name, (_, cval) in cpatch.items():
            if cval is None or name not in upatch:
                continue
            fc = cval[1] if cval[0] == "nonuniform" else cval[1][None, :]
            _, uval = upatch[name]
            if uval is None:  # noSlip: zero
                continue
            uv = uval[1] if uval[0] == "nonuniform" else np.broadcast_to(uval[1], fc.shape)
            bx, by = index(fc)
            G[bx, by] = uv[:, :2]
        self.G = G
        self.U = U
        self._grid = fvc.FVGrid(self.xn, self.yn, G[..., 0], G[..., 1])

    def sample(self, x, y) -> np.ndarray:
        """(u, v) at the points, shape (n, 2): bilinear, points outside clipped onto the edge."""
        return self._grid.sample(x, y)


def patch_diagnostics(case: Path, t: float, c: dict, mesh: dict) -> dict:
    """Fluxes and reverse flow on inlet/outlet at time t (per unit depth), pressure range in Pa."""
    tdir = time_dir(case, t)
    area = mesh["dx"] * mesh["dz"]
    phi = read_patches(tdir / "phi", 1)
    cpatch = read_patches(case / "0" / "C", 3)
    upatch = read_patches(tdir / "U", 3)
    ph_out = np.atleast_1d(phi["outlet"][1][1]).astype(float)
    ph_in = np.atleast_1d(phi["inlet"][1][1]).astype(float)
    un_out = ph_out / area  # outward normal (+y) velocity on outlet faces
    xo = cpatch["outlet"][1][1][:, 0]
    uo = upatch["outlet"][1][1]
    uo = np.broadcast_to(uo, (len(xo), 3)) if upatch["outlet"][1][0] == "uniform" else uo
    p = read_internal(tdir / "p", 1) * c["rho"]
    U = read_internal(tdir / "U", 3)
    pp = read_patches(tdir / "p", 1)["outlet"][1]
    p_out = np.atleast_1d(pp[1]) * c["rho"]
    k = int(np.argmin(un_out))
    return {
        "time": t,
        "U_inlet_bc": float(inlet_speed(t, c["u_peak"], c["period"])),
        "Q_in": float(-ph_in.sum() / mesh["dz"]) + 0.0,
        "Q_out_net": float(ph_out.sum() / mesh["dz"]) + 0.0,
        "Q_out_reverse": float(-ph_out[ph_out < 0].sum() / mesh["dz"]) + 0.0,
        "max_inflow_outlet": float(max(0.0, -un_out.min())),
        "x_max_inflow": float(xo[k]),
        "max_inflow_outlet_face_U": float(max(0.0, -uo[:, 1].min())),
        "max_outflow_outlet": float(max(0.0, un_out.max())),
        "reverse_fraction": float(np.mean(un_out < 0)),
        "mean_inflow_outlet": float(-un_out[un_out < 0].mean()) if (un_out < 0).any() else 0.0,
        "p_min_Pa": float(p.min()), "p_max_Pa": float(p.max()),
        "p_outlet_min_Pa": float(p_out.min()),
        "speed_max": float(np.hypot(U[:, 0], U[:, 1]).max()),
    }


def parse_log(log: Path) -> dict:
    text = log.read_text(errors="replace")
    co = [float(m) for m in re.findall(r"Courant Number mean: \S+ max: (\S+)", text)]
    dts = [float(m) for m in re.findall(r"(?m)^deltaT = (\S+)", text)]
    steps = len(re.findall(r"(?m)^Time = ", text))
    ex = re.findall(r"ExecutionTime = (\S+) s\s+ClockTime = (\S+) s", text)
    build = re.search(r"Build\s*:\s*(.+)", text)
    return {"steps": steps, "max_Co": max(co) if co else float("nan"),
            "dt_min": min(dts) if dts else float("nan"), "dt_max": max(dts) if dts else float("nan"),
            "execution_s": float(ex[-1][0]) if ex else float("nan"),
            "clock_s": float(ex[-1][1]) if ex else float("nan"),
            "build": build.group(1).strip() if build else "?"}


def sample_profiles(field: FVField, ds: float = SAMPLE_DS) -> pd.DataFrame:
    frames = []
    for line in fvc.LINES:
        pts = fvc.line_points(line, ds)
        uv = field.sample(pts["x"].to_numpy(), pts["y"].to_numpy())
        pts["u"], pts["v"] = uv[:, 0], uv[:, 1]
        frames.append(pts)
    return pd.concat(frames, ignore_index=True)


def sample_grid(field: FVField, ds: float = SAMPLE_DS) -> dict[str, np.ndarray]:
    """The velocity on a regular grid of spacing ``ds`` covering the whole domain (walls included): the
    arrays :func:`analysis.fv_compare.write_field` stores, for comparisons anywhere in the cavity."""
    xs = np.linspace(field.xn[0], field.xn[-1], int(round((field.xn[-1] - field.xn[0]) / ds)) + 1)
    ys = np.linspace(field.yn[0], field.yn[-1], int(round((field.yn[-1] - field.yn[0]) / ds)) + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    uv = field.sample(X.ravel(), Y.ravel()).reshape(xs.size, ys.size, -1)
    return {"x": xs, "y": ys, "u": uv[..., 0], "v": uv[..., 1]}


def write_grid(res: Path, N: int, t: float, field: FVField) -> None:
    """``fv_field_N{N}_t{t}.npz`` in ``res``: :func:`sample_grid` of the field."""
    p = fvc.fv_field_path(res, N, t)
    fvc.write_field(p, **sample_grid(field))
    print(f"wrote {p}")


def sample_times(t_end: float) -> list[float]:
    ts = [t for t in fvc.TIMES if t <= t_end + 1e-9]
    return ts or [t_end]


# ---------------------------------------------------------------------------------------------- driver
def run_case(c: dict, N: int, t_end: float, out: Path, env: dict, outlet_bc: str, argv: str = "") -> dict:
    case = out / case_name(c, N, outlet_bc)
    print(f"[N={N}] writing {case}", flush=True)
    mesh = write_case(case, c, N, t_end, outlet_bc)
    walls = {}
    cmds = [(["blockMesh"], "log.blockMesh"), (["checkMesh"], "log.checkMesh"),
            (["pimpleFoam"], "log.pimpleFoam"), (["postProcess", "-func", "writeCellCentres", "-time", "0"],
                                                 "log.writeCellCentres")]
    t0 = time.perf_counter()
    for args, log in cmds:
        print(f"[N={N}] {' '.join(args)} -case {case} > {log}", flush=True)
        walls[args[0]] = run_tool(args, case, env, log)
        print(f"[N={N}]   {walls[args[0]]:.1f} s", flush=True)
    if "Mesh OK" not in (case / "log.checkMesh").read_text(errors="replace"):
        print(f"[N={N}] warning: checkMesh did not report 'Mesh OK'", flush=True)
    info = {"N": N, "case": str(case), "t_end": t_end, "outlet_bc": outlet_bc, "mesh": mesh, "argv": argv,
            "wall_s": walls, "wall_total_s": time.perf_counter() - t0, "version": openfoam_version(env),
            "commands": [" ".join([*a, "-case", str(case)]) for a, _ in cmds],
            "log": parse_log(case / "log.pimpleFoam")}
    (case / "run_info.json").write_text(json.dumps(info, indent=1))
    return info


def case_name(c: dict, N: int, outlet_bc: str) -> str:
    return f"{c['name']}-{N}" + ("" if outlet_bc == "totalPressure" else f"-{outlet_bc}")


def _rel(p) -> str:
    p = Path(p).resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def write_summary(path: Path, c: dict, infos: list[dict], diags: pd.DataFrame, mesh_check: pd.DataFrame | None,
                  argv: list[str], plots: list[Path], bc_check=None) -> None:
    i0 = infos[0]
    L = [f"# Finite-volume reference: {c['name']} (OpenFOAM pimpleFoam)", "",
         "Written by `validation/lv_simplified_fv.py`.", "",
         "## Case", "",
         f"* Domain x in [{c['x0']:g}, {c['x1']:g}] m, y in [{c['y0']:g}, {c['y1']:g}] m (2-D, one cell thick, "
         "empty front/back).",
         f"* Top edge: inlet x in [{c['inlet'][0]:g}, {c['inlet'][1]:g}] m (uniform, -y, U(t) = u_peak (1 - ((t' - "
         f"T/2)/(T/2))^2), u_peak = {c['u_peak']:g} m/s, T = {c['period']:g} s, tabulated every {TABLE_DT} s), "
         f"wall, outlet x in [{c['outlet'][0]:g}, {c['outlet'][1]:g}] m; all other edges no-slip walls.",
         f"* Blood: rho = {c['rho']:g} kg/m^3, mu = {c['mu']:.4g} Pa s, nu = {c['nu']:.6g} m^2/s; start from rest, "
         f"t_end = {i0['t_end']:g} s.",
         f"* Outlet: `{i0['outlet_bc']}`"
         + (" p0 = 0 (static p = 0 where fluid leaves, total p = 0 where it comes back in, i.e. static "
            "-rho|U|^2/2) with `pressureInletOutletVelocity`" if i0["outlet_bc"] == "totalPressure"
            else " p = 0 with `pressureInletOutletVelocity`") + "; inlet p zeroGradient.",
         "* Numerics: pimpleFoam (PISO mode: 1 outer, 2 pressure correctors), second-order backward differencing "
         "in time, linearUpwind convection, Gauss linear corrected diffusion, adjustable time step with "
         f"maxCo = {MAX_CO}.",
         "* Sampling: bilinear interpolation of the cell-centre velocity, extended by the boundary-face values "
         f"(zero on walls), every {SAMPLE_DS * 1e3:g} mm along the lines of `analysis.fv_compare.LINES`; "
         "s = y + 0.10 m on x = 0.025, s = x on the horizontal lines.",
         "", "## Commands", "", f"OpenFOAM: {i0['version']}, build `{i0['log']['build']}`.", "", "```",
         *dict.fromkeys(i.get("argv") or "(not recorded)" for i in infos)]
    if "--skip-run" in argv:
        L.append(" ".join(argv) + "   # this report")
    for info in infos:
        L += info["commands"]
    L += ["```", "", "## Runs", "",
          "| N | cells | dx [mm] | steps | dt min..max [s] | max Co | pimpleFoam wall [s] | all tools wall [s] |",
          "|---|---|---|---|---|---|---|---|"]
    for info in infos:
        m, lg = info["mesh"], info["log"]
        L.append(f"| {info['N']} | {m['cells']} | {m['dx'] * 1e3:g} | {lg['steps']} | "
                 f"{lg['dt_min']:.3g}..{lg['dt_max']:.3g} | {lg['max_Co']:.3f} | {info['wall_s']['pimpleFoam']:.1f} | "
                 f"{info['wall_total_s']:.1f} |")
    L += ["", "Wall times on a 2-core machine shared with other jobs, serial runs.", "",
          "## Inlet/outlet flow and reverse flow through the outlet", "",
          "Per unit depth; Q_in from the inlet flux, Q_out_net the net outlet flux (positive out), Q_reverse the "
          "flux coming back in through the outlet; max inflow = max over outlet faces of -phi/|Sf| (m/s, the "
          "face-normal inflow velocity); p in Pa (kinematic p x rho).", "",
          "| N | t [s] | U_in(t) [m/s] | Q_in [m^2/s] | Q_out_net [m^2/s] | Q_reverse [m^2/s] | outlet faces with "
          "inflow | max inflow [m/s] at x [m] | mean inflow [m/s] | max outflow [m/s] | p min..max [Pa] | "
          "max speed [m/s] |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in diags.itertuples():
        L.append(f"| {r.N} | {r.time:g} | {r.U_inlet_bc:.4f} | {r.Q_in:.4g} | {r.Q_out_net:.4g} | {r.Q_out_reverse:.4g}"
                 f" | {r.reverse_fraction * 100:.0f} % | {r.max_inflow_outlet:.3f} at {r.x_max_inflow:.4f} | "
                 f"{r.mean_inflow_outlet:.3f} | {r.max_outflow_outlet:.3f} | {r.p_min_Pa:.1f}..{r.p_max_Pa:.1f} | "
                 f"{r.speed_max:.3f} |")
    last = diags[np.isclose(diags["time"], diags["time"].max())]
    if len(last):
        fine = last.loc[last["N"].idxmax()]
        L += ["", f"**Max inflow velocity through the outlet at t = {fine.time:g} s: "
              f"{fine.max_inflow_outlet:.3f} m/s** "
              f"(finest mesh N = {int(fine.N)}, face-normal, at x = {fine.x_max_inflow:.4f} m; "
              + ", ".join(f"N = {int(r.N)}: {r.max_inflow_outlet:.3f} m/s" for r in last.itertuples()) + ")."]
        dxf = c["x1"] / fine.N
        if fine.max_inflow_outlet > 0 and abs(fine.x_max_inflow - c["outlet"][0]) < dxf:
            L += ["", "The maximum sits on the outlet face next to the wall segment (the corner at x = "
                  f"{c['outlet'][0]:g} m, where the shear layer shed by the wall segment meets the outlet); it is a "
                  "near-singular one-face value that changes with the mesh and with the outlet BC (see below), so "
                  "the mean inflow velocity over the inflow faces and Q_reverse are the robust numbers: "
                  + ", ".join(f"N = {int(r.N)}: mean {r.mean_inflow_outlet:.3f} m/s, Q_reverse {r.Q_out_reverse:.3g}"
                              " m^2/s" for r in last.itertuples()) + "."]
    if mesh_check is not None and len(mesh_check):
        L += ["", "## Mesh check", "",
              "Differences of the sampled profiles, coarse minus fine (fine interpolated onto the same points); "
              f"fractions are of u_peak = {c['u_peak']:g} m/s.", "",
              "| meshes | line | t [s] | RMS du [m/s] | max du [m/s] | RMS dv [m/s] | max dv [m/s] | RMS du/u_peak |"
              " max du/u_peak | RMS dv/u_peak | max dv/u_peak |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in mesh_check.itertuples():
            L.append(f"| {r.N_coarse} vs {r.N_fine} | {r.line} | {r.time:g} | {r.rms_u:.4f} | {r.max_u:.4f} | "
                     f"{r.rms_v:.4f} | {r.max_v:.4f} | {r.rms_u_frac:.3f} | {r.max_u_frac:.3f} | {r.rms_v_frac:.3f} | "
                     f"{r.max_v_frac:.3f} |")
        L += ["", "Overlay plots: " + ", ".join(f"`{p.name}`" for p in plots) + "."]
    if bc_check is not None:
        table, info, dg = bc_check
        L += ["", "## Outlet BC sensitivity", "",
              f"Mesh N = {int(table['N'].iloc[0])} rerun with `--outlet-bc {info['outlet_bc']}` "
              f"(`{_rel(info['case'])}`, pimpleFoam {info['wall_s']['pimpleFoam']:.1f} s); differences "
              f"{table['outlet_bc'].iloc[0]} of the profiles, fractions of u_peak:", "",
              "| line | t [s] | RMS du [m/s] | max du [m/s] | RMS dv [m/s] | max dv [m/s] | RMS du/u_peak | "
              "max du/u_peak | RMS dv/u_peak | max dv/u_peak |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in table.itertuples():
            L.append(f"| {r.line} | {r.time:g} | {r.rms_u:.4f} | {r.max_u:.4f} | {r.rms_v:.4f} | {r.max_v:.4f} | "
                     f"{r.rms_u_frac:.3f} | {r.max_u_frac:.3f} | {r.rms_v_frac:.3f} | {r.max_v_frac:.3f} |")
        L += ["", f"Outlet with `{info['outlet_bc']}`:", ""]
        for r in dg.itertuples():
            L.append(f"* t = {r.time:g} s: max inflow {r.max_inflow_outlet:.3f} m/s at x = {r.x_max_inflow:.4f} m "
                     f"(mean over the inflow faces {r.mean_inflow_outlet:.3f} m/s), "
                     f"Q_reverse = {r.Q_out_reverse:.4g} m^2/s, inflow on {r.reverse_fraction * 100:.0f} % of the "
                     f"outlet faces, p {r.p_min_Pa:.1f}..{r.p_max_Pa:.1f} Pa")
    L += ["", "## Files", "", "* `fv_N{N}_t{t}.csv`: line, s, x, y, u, v (m, m/s)",
          "* `fv_mesh_check.csv`: the mesh-check table above", "* `fv_diagnostics.csv`: the inlet/outlet table above",
          "* `fv_outlet_bc_check.csv`: the outlet-BC table (when that run exists)",
          f"* run directories: {', '.join('`' + _rel(i['case']) + '`' for i in infos)} "
          "(git-ignored; logs `log.*`, `run_info.json`)", ""]
    path.write_text("\n".join(L))


def outlet_bc_check(c: dict, out: Path, profiles: dict, diags: pd.DataFrame, outlet_bc: str, times: list[float]):
    """Profiles of the finest mesh that has a finished run with the other outlet BC against that run.

    Returns (table, info, diagnostics of the other run) or None when there is no such run.
    """
    other = "fixedValue" if outlet_bc == "totalPressure" else "totalPressure"
    found = [n for n in sorted(profiles, reverse=True) if (out / case_name(c, n, other) / "run_info.json").exists()]
    if not found:
        return None
    nf = found[0]
    info_p = out / case_name(c, nf, other) / "run_info.json"
    info = json.loads(info_p.read_text())
    if info["t_end"] < max(times) - 1e-9:
        return None
    case = Path(info["case"])
    frames, dg = [], []
    for t in times:
        df = sample_profiles(FVField(case, t, c, info["mesh"]))
        df.insert(1, "time", t)
        frames.append(df)
        dg.append({"N": nf, **patch_diagnostics(case, t, c, info["mesh"])})
    table = fvc.compare_profiles(pd.concat(frames, ignore_index=True), profiles[nf], c["u_peak"])
    table.insert(0, "N", nf)
    table.insert(0, "outlet_bc", f"{other} - {outlet_bc}")
    return table, info, pd.DataFrame(dg)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cells", type=int, nargs="+", default=[50, 100], help="cells across the width (each mesh)")
    ap.add_argument("--t-end", type=float, default=None, help="end time, s (default: the scene's run.t_end)")
    ap.add_argument("--out", type=Path, default=RUNS, help="parent of the case directories (default runs/fv)")
    ap.add_argument("--results", type=Path, default=RESULTS,
                    help="CSV/PNG/md output (default validation/lv_simplified)")
    ap.add_argument("--scene", type=Path, default=SCENE)
    ap.add_argument("--outlet-bc", choices=["totalPressure", "fixedValue"], default="totalPressure")
    ap.add_argument("--skip-run", action="store_true", help="reuse finished case directories (no OpenFOAM needed)")
    ap.add_argument("--fields-only", action="store_true",
                    help="with --skip-run: only (re)write the fv_field_N*_t*.npz grids of the finished cases")
    args = ap.parse_args(argv)
    cmd = ["python", os.path.relpath(Path(__file__).resolve(), Path.cwd()), *(sys.argv[1:] if argv is None else argv)]
    c = load_case(args.scene)
    t_end = c["t_end"] if args.t_end is None else args.t_end
    out = args.out if args.out.is_absolute() else Path.cwd() / args.out
    res = args.results if args.results.is_absolute() else Path.cwd() / args.results
    res.mkdir(parents=True, exist_ok=True)

    infos = []
    if args.skip_run:
        for N in args.cells:
            info_p = out / case_name(c, N, args.outlet_bc) / "run_info.json"
            if not info_p.exists():
                print(f"no finished run {info_p.parent}; run without --skip-run", file=sys.stderr)
                return 1
            infos.append(json.loads(info_p.read_text()))
        t_end = infos[0]["t_end"]
        if args.fields_only:
            for info in infos:
                for t in sample_times(info["t_end"]):
                    write_grid(res, info["N"], t, FVField(Path(info["case"]), t, c, info["mesh"]))
            return 0
    else:
        env = find_openfoam()
        if env is None:
            print("OpenFOAM was not found (no pimpleFoam/blockMesh on PATH and no etc/bashrc in "
                  + ", ".join(BASHRC_CANDIDATES) + ").\nInstall it, e.g. `apt-get install -y openfoam` "
                  "(Debian, v1912), or source its etc/bashrc, and rerun.", file=sys.stderr)
            return 2
        print(openfoam_version(env), flush=True)
        for N in args.cells:
            mesh_blocks(c, N)  # fail early on an unusable N
        for N in args.cells:
            infos.append(run_case(c, N, t_end, out, env, args.outlet_bc, " ".join(cmd)))

    times = sample_times(t_end)
    profiles, diags = {}, []
    for info in infos:
        N, case = info["N"], Path(info["case"])
        frames = []
        for t in times:
            field = FVField(case, t, c, info["mesh"])
            df = sample_profiles(field)
            write_grid(res, N, t, field)
            p = fvc.fv_csv_path(res, N, t)
            df[["line", "s", "x", "y", "u", "v"]].to_csv(p, index=False, float_format="%.8g")
            print(f"wrote {p}")
            df.insert(1, "time", t)
            frames.append(df)
            diags.append({"N": N, **patch_diagnostics(case, t, c, info["mesh"])})
        profiles[N] = pd.concat(frames, ignore_index=True)
    diags = pd.DataFrame(diags)
    diags.to_csv(res / "fv_diagnostics.csv", index=False, float_format="%.6g")

    mesh_check, plots = None, []
    if len(infos) > 1:
        ns = sorted(profiles)
        rows = []
        for i, n in enumerate(ns):
            for nf in ns[i + 1:]:
                d = fvc.compare_profiles(profiles[n], profiles[nf], c["u_peak"])
                d.insert(0, "N_fine", nf)
                d.insert(0, "N_coarse", n)
                rows.append(d)
        mesh_check = pd.concat(rows, ignore_index=True)
        mesh_check.to_csv(res / "fv_mesh_check.csv", index=False, float_format="%.6g")
        print(f"wrote {res / 'fv_mesh_check.csv'}")
        print(mesh_check.to_string(index=False, float_format=lambda x: f"{x:.4f}"))
        for t in times:
            sets = {f"FV N={n} (dx = {c['x1'] / n * 1e3:g} mm)": profiles[n] for n in sorted(profiles)}
            fig = fvc.profiles_figure(sets, t, f"{c['name']}: FV mesh check, t = {t:g} s")
            p = res / f"fv_mesh_t{t:g}.png"
            fig.savefig(p, dpi=120)
            plots.append(p)
            print(f"wrote {p}")
    bc_check = outlet_bc_check(c, out, profiles, diags, args.outlet_bc, times)
    if bc_check is not None:
        bc_check[0].to_csv(res / "fv_outlet_bc_check.csv", index=False, float_format="%.6g")
        print(f"wrote {res / 'fv_outlet_bc_check.csv'}")
    write_summary(res / "fv_summary.md", c, infos, diags, mesh_check, cmd, plots, bc_check)
    print(f"wrote {res / 'fv_summary.md'}")
    print(diags.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
