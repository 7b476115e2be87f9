"""Shared fixtures: compile the engine once per session on tiny scenes."""

import pytest

import hemosph


@pytest.fixture(scope="session")
def compiled():
    """Run two steps of a tiny cavity so every compiled function is built (or loaded from cache) once."""
    sim = hemosph.Simulation(hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01}))
    sim.step()
    sim.step()
    return True


def pytest_configure(config):
    """Register hemosph's pytest plugin (the hemosph_store fixture) when the installed package's ``pytest11``
    entry point does not: an install made before the plugin moved to hemosph.app.pytest_plugin."""
    import hemosph.app.pytest_plugin as plugin

    if not config.pluginmanager.is_registered(plugin):
        config.pluginmanager.register(plugin, "hemosph.app.pytest_plugin")
