"""hemosph: Lagrangian hemodynamics with a compiled SPH solver.

Public API (re-exports only, loaded on first use so that ``import hemosph`` and reading a store load no
numba):

* :func:`load_scene` - a built-in scene name (``cavity``, ...) or a TOML path, plus dotted overrides
* :func:`simulate` - run a scene and write a run directory (store)
* :func:`open_store` - read a run directory: frames, snapshots, globals, histories
* :class:`Scene`, :class:`SceneError`, :class:`Unstable`

The package's layers, each a subpackage importing only the ones below it (checked by the import-linter
contracts in ``pyproject.toml``): ``config`` -> ``physics`` -> ``setup`` -> ``run`` -> ``io`` -> (the
``analysis`` package) -> ``app``.
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("hemosph")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+unknown"

_EXPORTS = {
    "load_scene": "hemosph.config.scene",
    "Scene": "hemosph.config.scene",
    "SceneError": "hemosph.config.scene",
    "Unstable": "hemosph.run.diagnostics",
    "simulate": "hemosph.app.simulate",
    "Simulation": "hemosph.run.solver",
    "RunResult": "hemosph.app.simulate",
    "open_store": "hemosph.io.store",
}

__all__ = ["load_scene", "simulate", "open_store", "Scene", "SceneError", "Unstable", "Simulation",
           "RunResult", "__version__"]


def __getattr__(name):
    """The public names, imported from their layer on first use (PEP 562)."""
    if name == "testing":  # the assertion helpers (``from hemosph import testing``)
        return import_module("hemosph.app.testing")
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'hemosph' has no attribute {name!r}") from None
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
