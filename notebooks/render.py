"""Run the notebooks and write their gallery pages: prose, code, printed output and figures, readable on GitHub.

Contract
--------
``python notebooks/render.py [NAME ...] [--small] [--store RUN] [--gallery DIR] [--out DIR] [--max-width PX]``
runs each notebook (default: every ``notebooks/*.py`` but this file, in full mode; ``--small`` sets
``HEMOSPH_NOTEBOOK_SMALL=1``, ``--store`` ``HEMOSPH_NOTEBOOK_STORE``) in a fresh Python process of its own, cell
by cell, and writes ``DIR/NAME.md`` (default ``notebooks/gallery``) and its figures into ``DIR/NAME/``:

* a jupytext percent-format notebook is split at its ``# %%`` lines; a ``# %% [markdown]`` cell is written as
  markdown (its ``# `` prefixes removed), a code cell as a fenced ``python`` block followed by what it printed
  (stdout, fenced; at most ``MAX_LINES`` lines, the rest counted), then every PNG the cell wrote or rewrote
  below the notebook's output folder (``HEMOSPH_NOTEBOOK_OUT``, default ``--out`` = ``runs/notebooks``),
  scaled down to ``--max-width`` pixels (default 800) and re-encoded with a 128-colour palette to keep the
  committed gallery small;
* a code cell tagged ``prose`` (``# %% tags=["prose"]``) prints markdown built from the numbers of the run
  (the "Reading the numbers" paragraphs): its output is written as markdown, its code folded below it, so the
  prose of a page always quotes the run it shows;
* the page starts with how it was made (command, mode, date, the checkout's commit, the machine) and ends
  with the notebook's wall time; paths below the checkout are written relative to it;
* a cell that raises stops the notebook: the page is written up to it with the traceback, and the exit code
  is 1.  Exit 0 when every page was written.

``make notebooks`` runs it in full mode; ``tests/test_notebooks.py`` runs it on a small notebook and checks
the page.  Needs nothing beyond the notebooks' own imports (Pillow comes with matplotlib): no Jupyter.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import re
import subprocess
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
MAX_LINES = 80
_CELL = re.compile(r"^# %%(?P<rest>.*)$")


def parse(text: str) -> list[dict]:
    """The cells of a percent-format notebook: ``{"kind": "markdown"|"code", "source": str, "tags": [...]}``
    (the jupytext header and empty cells dropped)."""
    lines = text.splitlines()
    if lines and lines[0].strip() == "# ---":  # the jupytext header
        end = next((i for i in range(1, len(lines)) if lines[i].strip() == "# ---"), 0)
        lines = lines[end + 1:]
    cells, cur = [], None
    for line in lines:
        m = _CELL.match(line)
        if m:
            rest = m.group("rest")
            tags = re.search(r"tags\s*=\s*(\[[^\]]*\])", rest)
            cur = {"kind": "markdown" if "[markdown]" in rest else "code", "lines": [],
                   "tags": json.loads(tags.group(1)) if tags else []}
            cells.append(cur)
        elif cur is not None:
            cur["lines"].append(line)
    out = []
    for c in cells:
        if c["kind"] == "markdown":
            src = "\n".join(re.sub(r"^# ?", "", ln) if ln.startswith("#") else ln for ln in c["lines"])
        else:
            src = "\n".join(c["lines"])
        src = src.strip("\n")
        if src.strip():
            out.append({"kind": c["kind"], "source": src, "tags": c["tags"]})
    return out


def _pngs(folder: Path) -> dict[Path, tuple[int, int]]:
    return {p: (p.stat().st_mtime_ns, p.stat().st_size) for p in folder.rglob("*.png")} if folder.is_dir() else {}


def _shrink(src: Path, dst: Path, max_width: int) -> None:
    """A copy of the PNG ``src`` at most ``max_width`` pixels wide with a 128-colour palette."""
    from PIL import Image

    with Image.open(src) as im:
        im = im.convert("RGB")
        if im.width > max_width:
            im = im.resize((max_width, round(im.height * max_width / im.width)), Image.LANCZOS)
        im = im.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
        dst.parent.mkdir(parents=True, exist_ok=True)
        im.save(dst, optimize=True)


def _relative(text: str) -> str:
    """Paths below the checkout written relative to it."""
    return text.replace(str(ROOT) + os.sep, "").replace(str(ROOT), ".")


def _fence(text: str, lang: str = "") -> str:
    lines = text.rstrip("\n").splitlines()
    if len(lines) > MAX_LINES:
        lines = lines[:MAX_LINES] + [f"... ({len(lines) - MAX_LINES} more lines)"]
    body = "\n".join(lines)
    ticks = "````" if "```" in body else "```"
    return f"{ticks}{lang}\n{body}\n{ticks}"


def _commit() -> str:
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             timeout=30).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=30).stdout.strip()
        return (sha + (" (with uncommitted changes)" if dirty else "")) if sha else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def execute(nb: Path, page: Path, out_root: Path, max_width: int, small: bool) -> int:
    """Run the notebook ``nb`` cell by cell in this process and write its page (see the module docstring)."""
    name = nb.stem
    nb_out = out_root / name  # the notebooks write below HEMOSPH_NOTEBOOK_OUT/<name>
    fig_dir = page.parent / name
    if fig_dir.is_dir():
        for old in fig_dir.glob("*.png"):
            old.unlink()
    cells = parse(nb.read_text(encoding="utf-8"))
    ns = {"__name__": "__main__", "__file__": str(nb)}
    store = os.environ.get("HEMOSPH_NOTEBOOK_STORE")
    cmd = "python notebooks/render.py" + (" --small" if small else "") + (f" --store {_relative(store)}" if store
                                                                            else "") + f" {name}"
    parts = [f"<!-- written by notebooks/render.py from notebooks/{nb.name}; do not edit -->", "",
             f"*Rendered from [`notebooks/{nb.name}`](../{nb.name}) by `{cmd}` "
             f"({'small' if small else 'full'} mode) on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"commit {_commit()}, {platform.machine()} {os.cpu_count()} cores"
             + (f"; the store analysed: `{_relative(store)}` (HEMOSPH_NOTEBOOK_STORE)" if store else "")
             + ".  The prose, the printed output and the figures are this run's.*", ""]
    t0 = time.perf_counter()
    used: set[str] = set()
    rc = 0
    for k, cell in enumerate(cells):
        if cell["kind"] == "markdown":
            parts += [cell["source"], ""]
            continue
        before = _pngs(nb_out)
        buf = io.StringIO()
        err = None
        try:
            with contextlib.redirect_stdout(buf):
                exec(compile(cell["source"], f"{nb.name} cell {k}", "exec"), ns)
        except BaseException:  # noqa: BLE001 -- the page shows it, the exit code says it
            err = traceback.format_exc()
        printed = _relative(buf.getvalue())
        if "prose" in cell["tags"] and err is None:
            parts += [printed.strip(), "", "<details><summary>the cell that wrote this paragraph</summary>", "",
                      _fence(cell["source"], "python"), "", "</details>", ""]
        else:
            parts += [_fence(cell["source"], "python"), ""]
            if printed.strip():
                parts += [_fence(printed), ""]
        after = _pngs(nb_out)
        for src in sorted(p for p in after if before.get(p) != after[p]):
            rel = src.relative_to(nb_out)
            fname = "_".join(rel.parts)
            if fname in used:  # rewritten by a later cell: keep both
                fname = f"{rel.stem}_cell{k}.png"
            used.add(fname)
            _shrink(src, fig_dir / fname, max_width)
            parts += [f"![{rel.as_posix()}]({name}/{fname})", ""]
        if err is not None:
            parts += ["**This cell failed; the notebook stopped here.**", "", _fence(_relative(err)), ""]
            rc = 1
            break
    parts += [f"*Notebook wall time {time.perf_counter() - t0:.0f} s.*", ""]
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text("\n".join(parts), encoding="utf-8")
    return rc


def notebooks(names) -> list[Path]:
    every = sorted(p for p in HERE.glob("*.py") if p.name != Path(__file__).name)
    if not names:
        return every
    by = {p.stem: p for p in every} | {p.name: p for p in every}
    missing = [n for n in names if n not in by]
    if missing:
        raise SystemExit(f"render.py: no notebook {', '.join(missing)} (have: {', '.join(p.stem for p in every)})")
    return [by[n] for n in names]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", help="notebooks (stem or file name); default all")
    ap.add_argument("--small", action="store_true", help="HEMOSPH_NOTEBOOK_SMALL=1 (seconds, no solver)")
    ap.add_argument("--gallery", default=str(HERE / "gallery"), help="where the pages go (default notebooks/gallery)")
    ap.add_argument("--out", default=os.environ.get("HEMOSPH_NOTEBOOK_OUT", "runs/notebooks"),
                    help="HEMOSPH_NOTEBOOK_OUT: where the notebooks write (default runs/notebooks)")
    ap.add_argument("--store", help="HEMOSPH_NOTEBOOK_STORE: the run directory the notebooks that read one analyse")
    ap.add_argument("--max-width", type=int, default=800, help="width of the gallery's figures, pixels")
    ap.add_argument("--execute", help=argparse.SUPPRESS)  # the child: run one notebook in this process
    a = ap.parse_args(argv)
    gallery, out = Path(a.gallery).resolve(), Path(a.out).resolve()
    if a.execute:
        os.environ["HEMOSPH_NOTEBOOK_SMALL"] = "1" if a.small else "0"
        os.environ["HEMOSPH_NOTEBOOK_OUT"] = str(out)
        os.environ.setdefault("MPLBACKEND", "Agg")
        nb = Path(a.execute)
        return execute(nb, gallery / f"{nb.stem}.md", out, a.max_width, a.small)
    rc = 0
    for nb in notebooks(a.names):
        print(f"== {nb.name} -> {gallery / (nb.stem + '.md')}", flush=True)
        args = [sys.executable, str(Path(__file__).resolve()), "--execute", str(nb), "--gallery", str(gallery),
                "--out", str(out), "--max-width", str(a.max_width)] + (["--small"] if a.small else [])
        env = {**os.environ, "MPLBACKEND": "Agg"}
        if a.store:
            env["HEMOSPH_NOTEBOOK_STORE"] = str(Path(a.store).absolute())
        r = subprocess.run(args, env=env)
        if r.returncode != 0:
            print(f"render.py: {nb.name} failed (exit {r.returncode}); its page shows where", file=sys.stderr)
            rc = 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
