"""A newcomer's first hour with the command line (issue 24): scene names that the working directory cannot
break, ``python -m hemosph``, ``--version``, a closed output pipe, a missing optional package."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import hemosph
from hemosph.app import cli
from hemosph.config.scene import SceneError, load_scene
from hemosph.io.store import Recorder

ROOT = Path(__file__).resolve().parents[1]


def _hemosph(*args, cwd=None, **kw):
    """``python -m hemosph ARGS`` with this source tree first on the path."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "hemosph", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, **kw)


# --- name resolution -------------------------------------------------------------------------------------
# As an editable install does: hemosph comes from the source tree through a finder that sits behind the path
# finder, with the working directory first on sys.path (python -c, a notebook).  A folder named geometries in
# the working directory is then a namespace package that the path finder returns first.
_SHADOWED = textwrap.dedent("""
    import os, sys
    from importlib.machinery import PathFinder
    ROOT = {root!r}
    sys.path[:] = [""] + [p for p in sys.path if p and os.path.realpath(p) != ROOT]

    class SourceTree:
        @staticmethod
        def find_spec(name, path=None, target=None):
            if name in ("hemosph", "geometries", "analysis"):
                return PathFinder.find_spec(name, [ROOT])
            return None

    sys.meta_path.insert(sys.meta_path.index(PathFinder) + 1, SourceTree)
    import hemosph
    assert hemosph.__file__.startswith(ROOT), hemosph.__file__
""")


def _run_shadowed(tmp_path, body):
    (tmp_path / "geometries").mkdir(exist_ok=True)
    (tmp_path / "geometries" / "notes.txt").write_text("a user's own folder\n")
    (tmp_path / "cavity").mkdir(exist_ok=True)  # e.g. left by `hemosph run cavity --out cavity`
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = _SHADOWED.format(root=str(ROOT)) + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)


def test_builtin_scene_loads_despite_a_geometries_folder_in_the_working_directory(tmp_path):
    r = _run_shadowed(tmp_path, """
        import importlib
        s = hemosph.load_scene("cavity")
        print(s.scene.name, s.numerics.dx)
        from hemosph.config.scene import builtin_names
        print(",".join(builtin_names()))
        # the geometry builders resolve to hemosph's package too (hemosph.setup.builders imports them)
        print(hasattr(importlib.import_module("geometries.lv_realistic"), "build_outline"))
        print(hemosph.load_scene("lv_realistic").geometry.builder)
    """)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split()
    assert lines[0] == "cavity" and float(lines[1]) == 0.0125
    assert lines[2] == "cavity,channel,duct,lv_beating,lv_realistic,lv_simplified"
    assert lines[3] == "True" and lines[4] == "lv_realistic"


def test_show_and_run_of_a_builtin_name_ignore_a_folder_of_that_name(tmp_path):
    r = _run_shadowed(tmp_path, """
        from hemosph.app.cli import main
        sys.exit(main(["show", "cavity"]))
    """)
    assert r.returncode == 0, r.stderr
    assert 'name = "cavity"' in r.stdout and "Traceback" not in r.stderr
    # run: stopped by validation (nothing is simulated), which is reached only if the name resolved
    r = _run_shadowed(tmp_path, """
        from hemosph.app.cli import main
        sys.exit(main(["run", "cavity", "--set", "numerics.dx=-1", "--out", "cavity"]))
    """)
    assert r.returncode == 2, r.stderr
    assert "numerics.dx must be > 0" in r.stderr and "Traceback" not in r.stderr


def test_a_folder_is_not_a_scene_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "myscene").mkdir()
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(SceneError, match="myscene is a directory, not a TOML file"):
        load_scene("myscene")
    with pytest.raises(SceneError, match="is a directory, not a TOML file"):
        load_scene("dir.toml")
    with pytest.raises(SceneError, match="is a directory"):
        load_scene("./myscene")
    assert cli.main(["show", "myscene"]) == 2


def test_a_path_written_as_one_is_a_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scene = load_scene("cavity").replace(**{"lid.u": 2.0})
    from hemosph.config.scene import dump_scene

    (tmp_path / "cavity.toml").write_text(dump_scene(scene))
    (tmp_path / "cavity").write_text(dump_scene(scene))
    assert load_scene("./cavity.toml").lid.u == 2.0
    assert load_scene("cavity.toml").lid.u == 2.0
    assert load_scene("./cavity").lid.u == 2.0
    assert load_scene(Path("cavity")).lid.u == 2.0
    assert load_scene("cavity").lid.u == 1.0  # a bare built-in name is the built-in scene
    with pytest.raises(SceneError, match="does not exist"):
        load_scene("./nope")


def test_a_bare_name_that_is_a_file_is_read(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from hemosph.config.scene import dump_scene

    (tmp_path / "mine").write_text(dump_scene(load_scene("cavity").replace(**{"lid.u": 3.0})))
    assert load_scene("mine").lid.u == 3.0


# --- python -m hemosph, --version ------------------------------------------------------------------------
def test_python_dash_m_hemosph_runs_the_cli():
    r = _hemosph("scenes")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["cavity", "channel", "duct", "lv_beating", "lv_realistic", "lv_simplified"]


def test_version_flag_prints_the_version(capsys):
    r = _hemosph("--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"hemosph {hemosph.__version__}"


# --- a closed pipe ---------------------------------------------------------------------------------------
def _with_stdout_closed(*args):
    """Run the CLI with its stdout a pipe whose reader has gone (``hemosph ARGS | head`` done)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "hemosph.app.cli", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    p.stdout.close()
    err = p.stderr.read().decode()
    p.stderr.close()
    return p.wait(timeout=120), err


def test_keys_into_a_closed_pipe_ends_without_a_traceback():
    rc, err = _with_stdout_closed("keys")
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert rc == 141


def test_store_info_into_a_closed_pipe_ends_without_a_traceback(tmp_path):
    run = tmp_path / "run"
    with Recorder(run, 'name = "box"\n') as rec:
        rec.add_globals({"step": 0, "t": 0.0, "dt": 1e-3})
    rc, err = _with_stdout_closed("store", "info", str(run))
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert rc == 141


# --- a missing optional package --------------------------------------------------------------------------
def _cli_without(module: str, argv: list[str]) -> subprocess.CompletedProcess:
    """The CLI run in a subprocess in which ``module`` cannot be imported."""
    code = (f"import sys; sys.modules[{module!r}] = None\n"
            f"from hemosph.app.cli import main\nsys.exit(main({argv!r}))")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_sweep_without_distributed_names_the_extra(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[sweep]\nscene = "cavity"\nt_end = 0.01\n[base]\n"numerics.dx" = 0.1\n'
                 '[[tasks]]\n"fluid.nu" = 0.01\n')
    r = _cli_without("distributed", ["sweep", str(f), "--out", str(tmp_path / "o")])
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert "distributed" in r.stderr and "pip install 'hemosph[sweep]'" in r.stderr


def test_export_vtk_without_pyvista_names_the_extra(tmp_path):
    """pyvista only writes the VTK files: an extra ('vtk'), not a core dependency (issue 24)."""
    from hemosph.app.testing import write_synthetic_store

    run = write_synthetic_store(tmp_path / "duct", "duct", n_samples=10)
    r = _cli_without("pyvista", ["export", "vtk", str(run), "--out", str(tmp_path / "vtk"), "--no-progress"])
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "pip install 'hemosph[vtk]'" in r.stderr
