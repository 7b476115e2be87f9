"""Particle kinds: the codes every layer stores in ``Particles.kind`` and in the store's ``kind`` column.

Plain data (no numba): the store readers and the analysis import it without loading the engine.  Compiled
code compares against the integer values, written as the named constants below (``FLUID``, ``WALL``, ...),
which numba folds as globals.
"""

from __future__ import annotations

from enum import IntEnum


class Kind(IntEnum):
    """What a particle is.  ``fluid`` moves; ``wall`` sits on a wall; ``ghost`` sits outside it."""

    fluid = 0
    wall = 1
    ghost = 2
    inlet = 3
    outlet = 4


KIND_NAMES = tuple(k.name for k in Kind)

# plain ints for compiled code (numba freezes module-level ints as constants)
FLUID = int(Kind.fluid)
WALL = int(Kind.wall)
GHOST = int(Kind.ghost)
INLET = int(Kind.inlet)
OUTLET = int(Kind.outlet)
