"""The ``hemosph`` command line.

    hemosph run SCENE [--set KEY=VALUE ...] [--t-end SECONDS] [--out DIR] [--threads N] [--no-progress]
                [--resume]     continue a killed run in DIR (default runs/NAME) from its last checkpoint
                               (prints the estimated steps and particles first; guards.max_steps_estimate;
                               DIR/run.log gets the start summary, progress, guard trips, end summary;
                               --no-progress prints progress lines on stderr instead of the bar)
    hemosph keys                    every scene key with its default, range and meaning
    hemosph scenes                  the built-in scenes
    hemosph show SCENE [--set ...]  the resolved scene as TOML
    hemosph store compact RUN | store info RUN | store verify RUN   (verify: exit 1 if a part or checkpoint is bad)
    hemosph export vtk RUN [--out DIR] [--t0 T] [--t1 T] [--ids 1,2] [--cohort ORIGIN] [--kinds K,..]
                [--fields F,..] [--no-progress]    ParaView files, streamed from the parts
    hemosph export xarray RUN [--out FILE.nc] [same filters but --kinds]   (alias: export cf) CF-1.11 trajectories
    hemosph sweep SWEEP.toml [--scheduler ADDRESS] [--out DIR] [--workers N] [--rerun] [--list]
    hemosph report RUN [--out DIR] [--cycle-period T] [--cycle K] [--first-cycle K]   the analysis report
    hemosph --version               also: python -m hemosph ...

SCENE is a built-in scene name (``hemosph scenes``; a folder of that name in the working directory does not
shadow it) or a TOML file (a name ending in .toml or holding a path separator is always a path).

Exit codes: 0 success, 2 bad input (scene, overrides, arguments, an output directory that cannot be
written, an optional package that is not installed), 3 the run went unstable (a guard stopped it; the
store and its last checkpoint stay readable), 1 the store could not be written during the run (an OS
error), 130 interrupted, 141 the output pipe was closed (``hemosph keys | head``); ``sweep``: 1 when
some task did not finish (its row in the results table says why).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

from hemosph.app.messages import fail as _fail
from hemosph.config.scene import SceneError  # plain Python: the CLI's start loads no numba

#: optional packages -> the extra that installs them (pyproject.toml)
EXTRAS = {"distributed": "sweep", "cryptography": "sweep", "xarray": "xarray", "netCDF4": "xarray", "duckdb": "big",
          "dask": "big", "pyvista": "vtk"}


def _overrides(pairs: list[str]) -> dict:
    out = {}
    for item in pairs or []:
        if "=" not in item:
            raise SystemExit(_fail(f"--set expects KEY=VALUE, got {item!r}"))
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _default_out(name: str) -> Path:
    base = Path("runs") / name
    if not (base / "manifest.json").exists():
        return base
    k = 1
    while (Path("runs") / f"{name}-{k}" / "manifest.json").exists():
        k += 1
    return Path("runs") / f"{name}-{k}"


def _check_out(out: Path, resume: bool) -> str | None:
    """Why the run directory ``out`` cannot take a store (None: it can).  Creates it, as the store would."""
    if out.exists() and not out.is_dir():
        return f"--out {out} exists and is not a directory"
    if (out / "manifest.json").exists() and not resume:
        return f"run directory {out} already holds a store; pass a new --out or --resume"
    anc = out
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        return f"cannot create the run directory {out}: {anc} is a file, not a directory"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        return f"cannot write the run directory {out}: {e.strerror or e}"
    return None


def _max_threads() -> int:
    """The most worker threads numba can start (NUMBA_NUM_THREADS, by default the CPU count)."""
    from numba import config

    return int(config.NUMBA_NUM_THREADS)


def _print_budget(scene, t_end: float | None) -> None:
    from hemosph.config import budget

    f = budget.first_step(scene)
    n = budget.estimate_steps(scene, t_end)
    p = budget.estimate_particles(scene)
    parts = f"about {p:.3g} fluid particles, " if p is not None else ""
    print(f"{scene.scene.name}: {parts}about {n:.3g} steps (first time step {f.dt:.3g} s, bound by the {f.bound}; "
          f"limit guards.max_steps_estimate = {scene.guards.max_steps_estimate:g})", flush=True)


def cmd_run(a) -> int:
    from hemosph.config.scene import SceneError, load_scene

    if a.t_end is not None and not (a.t_end > 0 and math.isfinite(a.t_end)):
        return _fail(f"--t-end must be > 0 and finite, got {a.t_end}")
    try:
        ov = _overrides(a.set)
        if a.threads is not None:
            ov["numerics.threads"] = a.threads
        if a.until_periodic is not None:
            ov["periodic.max_cycles"] = a.until_periodic
        if a.t_end is not None:  # the scene records the end time it runs to, and its step budget uses it
            ov["run.t_end"] = a.t_end
        scene = load_scene(a.scene, ov)
    except SceneError as e:
        return _fail(str(e))
    if scene.numerics.threads > _max_threads():
        return _fail(f"numerics.threads = {scene.numerics.threads} is more than the {_max_threads()} worker threads "
                     "numba can start here (NUMBA_NUM_THREADS, by default the CPU count)")
    if a.out:
        out = Path(a.out)
    else:
        out = Path("runs") / scene.scene.name if a.resume else _default_out(scene.scene.name)
    why = _check_out(out, a.resume)
    if why:
        return _fail(why)
    _print_budget(scene, a.t_end)
    from hemosph.app.simulate import simulate
    from hemosph.io.store import StoreError
    from hemosph.run.diagnostics import Unstable

    def terminated(signum, frame):  # SIGTERM: close the store as interrupted, exit 143 (128 + 15)
        raise SystemExit("terminated by SIGTERM")

    import signal

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        res = simulate(scene, out=out, t_end=a.t_end, progress="log" if a.no_progress else True, resume=a.resume,
                       start_if_missing=a.start_if_missing)
    except SystemExit as e:
        print(f"hemosph: {e}; the store at {out} holds what was committed (status interrupted).", file=sys.stderr)
        return 143
    except (FileExistsError, SceneError, StoreError) as e:
        return _fail(str(e))
    except Unstable as e:
        print(f"hemosph: {e}\nThe store at {out} holds everything recorded before the stop.", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"hemosph: interrupted; the store at {out} holds what was committed.", file=sys.stderr)
        return 130
    except OSError as e:
        print(f"hemosph: error: the store at {out} could not be written: {e} (status failed)", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    if a.resume:
        for path, why in res.skipped:
            print(f"hemosph: passed over the checkpoint {path}: {why}", file=sys.stderr)
        print("resumed from " + (f"the checkpoint at step {res.resumed_from}" if res.resumed_from is not None
                                 else "the start (no checkpoint)"))
    if scene.periodic.max_cycles:
        print(f"periodic state: reached at cycle {res.periodic_cycle} (the store's periodic table)"
              if res.periodic_cycle is not None else
              f"periodic state: not reached in {scene.periodic.max_cycles} cycles (the store's periodic table)")
    print(f"finished: {res.steps} steps to t = {res.t:.6g} s in {res.wall_s:.1f} s wall "
          f"({res.particle_steps_per_s / 1e6:.2f} M particle-steps/s, {res.n_fluid} fluid of "
          f"{res.n_particles} particles); store: {out}")
    return 0


def _stdout_closed() -> int:
    """The reader of stdout went away (``hemosph keys | head``): no traceback, and none at exit either."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is not a file (captured in tests)
        pass
    return 141


def main(argv: list[str] | None = None) -> int:
    """Run one command; bad input, a closed pipe and a missing optional package end in a message."""
    try:
        rc = _main(argv)
        sys.stdout.flush()
        return rc
    except BrokenPipeError:
        return _stdout_closed()
    except SceneError as e:  # e.g. the built-in scenes cannot be found
        return _fail(str(e))
    except KeyboardInterrupt:
        print("hemosph: interrupted", file=sys.stderr)
        return 130
    except ModuleNotFoundError as e:
        top = (e.name or "").split(".")[0]
        if top not in EXTRAS:
            raise
        return _fail(f"this command needs the optional package {top!r}, which is not installed: "
                     f"pip install 'hemosph[{EXTRAS[top]}]'")


def _main(argv: list[str] | None) -> int:
    import hemosph

    p = argparse.ArgumentParser(prog="hemosph", description="Lagrangian hemodynamics with SPH")
    p.add_argument("--version", action="version", version=f"hemosph {hemosph.__version__}")
    p.add_argument("--scene-dir", action="append", metavar="DIR",
                   help="a directory of user scenes (NAME.toml) and geometry builders (NAME.py), looked up after the "
                        "built-in ones; repeatable; prepended to HEMOSPH_SCENE_PATH")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene and write its store")
    r.add_argument("scene", help="built-in scene name or path to a TOML file")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key (dotted)")
    r.add_argument("--t-end", type=float, help="simulated end time, s (default: run.t_end)")
    r.add_argument("--out", help="run directory (default: runs/NAME)")
    r.add_argument("--until-periodic", type=int, metavar="MAX_CYCLES",
                   help="run a cyclic scene until its flow is periodic, at most MAX_CYCLES cycles (sets "
                        "periodic.max_cycles; the criterion's keys: hemosph keys, [periodic])")
    r.add_argument("--threads", type=int, help="worker threads")
    r.add_argument("--no-progress", action="store_true",
                   help="no progress bar: periodic progress lines on stderr instead (every 10 s or 5 %% of t_end)")
    r.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its newest checkpoint (same scene and --set); what it "
                        "recorded after the checkpoint is recorded again")
    r.add_argument("--start-if-missing", action="store_true",
                   help="with --resume: start a fresh run where --out holds no store (else that is refused)")
    sub.add_parser("keys", help="list every scene key")
    sub.add_parser("scenes", help="list the built-in scenes")
    sh = sub.add_parser("show", help="print the resolved scene")
    sh.add_argument("scene")
    sh.add_argument("--set", action="append", metavar="KEY=VALUE")
    from hemosph.app.animate import add_cli as add_animate_cli
    from hemosph.app.sweep import add_cli as add_sweep_cli
    from hemosph.io.export import add_cli as add_export_cli
    from hemosph.io.store import add_store_cli

    add_store_cli(sub)
    add_export_cli(sub)
    add_sweep_cli(sub)
    add_animate_cli(sub)
    rep = sub.add_parser("report", help="write the analysis report of a run (figures, tables, summary.md)")
    rep.add_argument("run", help="run directory (store)")
    rep.add_argument("--out", help="report directory (default: RUN/report)")
    rep.add_argument("--cycle-period", type=float, help="cycle length T, s (default: the scene's inlet.period, "
                     "or motion.period for a beating chamber)")
    rep.add_argument("--cycle", type=int, help="cycle k analysed, [t0 + k T, t0 + (k+1) T], t0 = 0 or a beating "
                     "chamber's motion.settle (default: the last complete one)")
    rep.add_argument("--uncertainty", help="a resolution study's table (validation/resolution/resolution.csv): its "
                     "values +- uncertainty in the report")
    rep.add_argument("--first-cycle", type=int, help="the first cycle the per-cycle residence pieces pool (the "
                     "periodic-state criterion; default 1: the start-up cycle 0 left out)")

    def cmd_report(args) -> int:
        from analysis.report import cli_main  # lazy: the analysis package loads only for this command

        return cli_main(args)

    rep.set_defaults(func=cmd_report)
    a = p.parse_args(argv)
    if a.scene_dir:  # before any scene is resolved; the environment also reaches the sweep's workers
        from hemosph.config.scene import SCENE_PATH_ENV

        os.environ[SCENE_PATH_ENV] = os.pathsep.join([*a.scene_dir, *filter(None, [os.environ.get(SCENE_PATH_ENV)])])
    if a.cmd == "run":
        return cmd_run(a)
    if hasattr(a, "func"):
        return a.func(a)
    from hemosph.config import scene as S

    if a.cmd == "keys":
        print(S.describe())
        return 0
    if a.cmd == "scenes":
        try:
            user = S.user_scene_names()
        except S.SceneError as e:
            return _fail(str(e))
        print("\n".join(S.builtin_names() + [f"{n}  (user: {f})" for n, f in user.items()]))
        return 0
    if a.cmd == "show":
        try:
            print(S.dump_scene(S.load_scene(a.scene, _overrides(a.set))), end="")
        except S.SceneError as e:
            return _fail(str(e))
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
