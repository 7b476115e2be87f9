"""The accuracy ablation table of issue 23 (validation/cavity/accuracy_ablation.md): centreline extrema against the
spectral solution of Botella & Peyret (1998) and RMS against Ghia et al. (1982) for chosen cavity cases.

    python validation/cavity_accuracy.py re1000-dx40-shifting re1000-dx40-taylor ...   # prints the table

Reads the rows of validation/cavity/summary.json (written by validation/cavity_ghia.py) and the cases' averaged
profiles (``validation/cavity/<case>_profiles.csv``); runs nothing.  The extrema are those of
:func:`analysis.cavity.spectral_extrema`, error in per cent of the spectral value (negative: a weaker jet); "mean
|err|" is the mean of the three extrema's |error| on the interpolated profiles.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from analysis import cavity as C

OUT = Path(__file__).resolve().parent / "cavity"


def extrema(case: str) -> dict:
    d = pd.read_csv(OUT / f"{case}_profiles.csv")
    return {k: C.spectral_extrema(pd.DataFrame({"y": d.y, "u": d[f"u_{k}"]}),
                                  pd.DataFrame({"x": d.y, "v": d[f"v_{k}"]})) for k in ("strip", "interp")}


def table(cases: list[str]) -> list[str]:
    rows = {r["case"]: r for r in json.loads((OUT / "summary.json").read_text())}
    lines = ["| case | change | dx | u_min err % strip / interp | v_max err % | v_min err % | mean abs err % (interp) "
             "| RMS u / v strip [U] | RMS u / v interp [U] | closest pair run [dx] | max drho run | wall s |",
             "|" + "---|" * 12]
    for c in cases:
        r = rows[c]
        e = extrema(c)
        cells = [f"{e['strip'][n]['err_pct']:+.2f} / {e['interp'][n]['err_pct']:+.2f}" for n in ("u_min", "v_max",
                                                                                             "v_min")]
        mean = sum(abs(e["interp"][n]["err_pct"]) for n in ("u_min", "v_max", "v_min")) / 3
        pair = r.get("min_pair_dx_run")
        lines.append(f"| {c} | {r['formulation']} | {r['dx']} | " + " | ".join(cells) + f" | {mean:.2f} "
                     f"| {r['rms_u_strip']:.4f} / {r['rms_v_strip']:.4f} | {r['rms_u_interp']:.4f} / "
                     f"{r['rms_v_interp']:.4f} | {'-' if pair is None else format(pair, '.3f')} "
                     f"| {r['max_drho_run']:.2%} | {r['wall_s']:.0f} |")
    return lines


if __name__ == "__main__":
    print("\n".join(table(sys.argv[1:])))
