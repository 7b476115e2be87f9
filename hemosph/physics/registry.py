"""Name lookups in the physics layer's registries (kernels, EOS, wall treatments, neighbour searches, rates
variants): one error message for an unknown name, listing the known ones."""

from __future__ import annotations


def lookup(registry, name: str, what: str, known=None):
    """``registry[name]``, else ValueError("unknown WHAT 'name'; known: ...") listing ``known`` (default the
    registry's keys)."""
    try:
        return registry[name]
    except KeyError:
        names = registry if known is None else known
        raise ValueError(f"unknown {what} {name!r}; known: {', '.join(names)}") from None
