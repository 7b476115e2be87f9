"""User scenes and geometry builders (issue 24): a directory named in HEMOSPH_SCENE_PATH (or given as
``hemosph --scene-dir DIR``) adds NAME.toml scenes and NAME.py builders after the built-in ones; ``hemosph
scenes`` lists them; a scene file names a builder but cannot bring its code."""

import pytest

import hemosph
from hemosph.app import cli
from hemosph.config import scene as S

BUILDER = '''
def build_outline():
    """A 12 mm x 3 mm box with its inlet on the left and its outlet on the right."""
    L, H = 0.012, 0.003
    return {"outline": [[0.0, 0.0], [L, 0.0], [L, H], [0.0, H]],
            "inlet": {"segment": [[0.0, H], [0.0, 0.0]]}, "outlet": {"segment": [[L, 0.0], [L, H]]}}
'''
SCENE = '''[scene]
name = "my_box"
type = "vessel"
description = "a user's box, built by its own builder"

[geometry]
builder = "my_box"

[inlet]
u_peak = 0.1

[fluid]
rho0 = 1000.0
nu = 1.0e-5

[numerics]
dx = 0.0003
u_max = 0.15
'''


@pytest.fixture
def user_dir(tmp_path, monkeypatch):
    d = tmp_path / "my_scenes"
    d.mkdir()
    (d / "my_box.py").write_text(BUILDER)
    (d / "my_box.toml").write_text(SCENE)
    (d / "cavity.toml").write_text(SCENE.replace('name = "my_box"', 'name = "cavity"'))  # shadowed by the built-in
    monkeypatch.setenv(S.SCENE_PATH_ENV, "")  # recorded: what the CLI sets is undone after the test
    return d


def test_a_user_scene_and_its_builder_load_and_build(user_dir, monkeypatch):
    with pytest.raises(S.SceneError, match="unknown scene 'my_box'"):
        S.load_scene("my_box")
    monkeypatch.setenv(S.SCENE_PATH_ENV, str(user_dir))
    sc = S.load_scene("my_box", {"numerics.dx": 0.0005})
    assert sc.geometry.builder == "my_box" and "my_box" in S.geometry_modules()
    assert S.load_scene("cavity").scene.type == "cavity"  # the built-in wins over a user file of its name
    sim = hemosph.Simulation(sc)  # the builder's outline becomes the particles' domain
    x = sim.P.x[sim.P.kind == 0]
    assert 0.0 < x.min() and x.max() < 0.012


def test_hemosph_scenes_lists_user_scenes_and_scene_dir_reaches_every_command(user_dir, capsys):
    assert cli.main(["--scene-dir", str(user_dir), "scenes"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "cavity" in out and f"my_box  (user: {user_dir / 'my_box.toml'})" in out
    assert not any(line.startswith("cavity  (user") for line in out)  # shadowed: not listed as a user scene
    assert cli.main(["--scene-dir", str(user_dir), "show", "my_box"]) == 0
    assert 'builder = "my_box"' in capsys.readouterr().out


def test_a_scene_cannot_name_a_builder_that_is_not_registered(user_dir, tmp_path, monkeypatch):
    stray = tmp_path / "elsewhere.toml"
    stray.write_text(SCENE.replace('name = "my_box"', 'name = "elsewhere"'))
    with pytest.raises(S.SceneError, match="geometry.builder must be a module of the geometries package or of a user"):
        S.load_scene(stray)  # my_box.py exists, but in no registered directory
    monkeypatch.setenv(S.SCENE_PATH_ENV, str(tmp_path / "missing"))
    with pytest.raises(S.SceneError, match="HEMOSPH_SCENE_PATH names .*missing.*not a directory"):
        S.load_scene("my_box")
