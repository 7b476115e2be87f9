"""pytest plugin for hemosph stores, registered as the ``pytest11`` entry point ``hemosph`` (or ``-p
hemosph.app.pytest_plugin``).  The assertion helpers it goes with are in :mod:`hemosph.app.testing`
(``from hemosph import testing``), which does not import pytest; only this module does.

Fixtures
--------
* ``hemosph_scene`` (session): the :class:`hemosph.Scene` that ``hemosph_store`` runs.  By default the
  ``duct`` scene with :data:`hemosph.app.testing.DEFAULT_OVERRIDES`; the ini options ``hemosph_scene`` (a
  built-in name or a TOML path) and ``hemosph_overrides`` (``KEY=VALUE`` lines) change it.  With
  ``hemosph_scene`` set, only the ini overrides apply; without it, the ini overrides are applied over the
  defaults.  A conftest may also override the fixture itself.
* ``hemosph_t_end`` (session): simulated end time, ini option ``hemosph_t_end`` (default
  :data:`hemosph.app.testing.DEFAULT_T_END`, 0.05 s).
* ``hemosph_store`` (session): runs the scene once per session with
  ``hemosph.simulate(scene, out=..., t_end=..., progress=False)`` into a session temp folder and returns
  its :class:`hemosph.io.store.Store`.

Import cost: pytest loads this module in every session of an environment where hemosph is installed, used or
not, so at import it loads pytest (already loaded) and nothing else -- no numpy, pandas, pyarrow, numba nor
any hemosph layer (the ``hemosph`` package itself only, which loads its names on first use).  The scene, the
defaults (:mod:`hemosph.app.testing`), the store and the solver are imported by the fixtures, when a test asks
for one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from hemosph.io.store import Store

__all__ = ["pytest_addoption", "hemosph_scene", "hemosph_t_end", "hemosph_store"]


def pytest_addoption(parser):
    # the help texts name the defaults without importing hemosph.app.testing (numpy, pandas, pyarrow)
    parser.addini("hemosph_scene", "scene (built-in name or TOML path) run by the hemosph_store fixture; "
                  "default hemosph.app.testing.DEFAULT_SCENE with DEFAULT_OVERRIDES", default="")
    parser.addini("hemosph_overrides", "dotted KEY=VALUE scene overrides for the hemosph_store fixture, one a line",
                  type="linelist", default=[])
    parser.addini("hemosph_t_end", "simulated end time (s) of the hemosph_store run; default "
                  "hemosph.app.testing.DEFAULT_T_END", default="")


def _ini_overrides(lines) -> dict:
    out = {}
    for line in lines:
        if "=" not in line:
            raise pytest.UsageError(f"hemosph_overrides expects KEY=VALUE lines, got {line!r}")
        k, v = line.split("=", 1)
        out[k.strip()] = v.strip()
    return out


@pytest.fixture(scope="session")
def hemosph_scene(pytestconfig):
    """The scene hemosph_store runs (see the module docstring); override it in a conftest to change it."""
    import hemosph
    from hemosph.app.testing import DEFAULT_OVERRIDES, DEFAULT_SCENE

    name = pytestconfig.getini("hemosph_scene").strip()
    ov = _ini_overrides(pytestconfig.getini("hemosph_overrides"))
    if not name:
        name, ov = DEFAULT_SCENE, {**DEFAULT_OVERRIDES, **ov}
    return hemosph.load_scene(name, ov)


@pytest.fixture(scope="session")
def hemosph_t_end(pytestconfig) -> float:
    from hemosph.app.testing import DEFAULT_T_END

    text = pytestconfig.getini("hemosph_t_end").strip()
    if not text:
        return DEFAULT_T_END
    try:
        return float(text)
    except ValueError:
        raise pytest.UsageError(f"hemosph_t_end expects a time in s, got {text!r}") from None


@pytest.fixture(scope="session")
def hemosph_store(hemosph_scene, hemosph_t_end, tmp_path_factory) -> Store:
    """Run ``hemosph_scene`` once per session to ``hemosph_t_end`` and return its store."""
    import hemosph

    out = tmp_path_factory.mktemp("hemosph-store")
    hemosph.simulate(hemosph_scene, out=out, t_end=hemosph_t_end, progress=False)
    return hemosph.open_store(out)
