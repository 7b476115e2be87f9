"""Boundaries of the step loop: the interface, and the registry of boundary kinds.

Contract
--------
* :class:`Boundary` (:mod:`.base`) is what the step loop of :class:`hemosph.run.solver.Simulation` talks to:
  a few hooks at fixed points of a step (``kinematics``, ``before_rates``, ``before_pressure``,
  ``after_rates``, ``after_step``), a ledger contribution and checkpoint arrays.  The wall set also gives
  the wall accelerations (``acceleration``).
* :data:`REGISTRY` maps a boundary kind's name to its class; one entry per kind.  :func:`build` makes a
  run's boundaries: the wall set of the chosen kind (``static``: :class:`.walls.WallSet`; ``moving``:
  :class:`.moving.MovingWalls`, which the Simulation chooses when the layout has ``motions``), then one
  boundary per opening of the layout, of the kind its ``boundary`` names, else the kind named like the
  opening's particle kind (``inlet``, ``outlet``).  A new kind is one new module and one line here (or
  :func:`register` on its class).
"""

from __future__ import annotations

from hemosph.config.kinds import KIND_NAMES
from hemosph.run.boundaries.base import Boundary, Changes, OpeningBoundary
from hemosph.run.boundaries.inlet import Inlet
from hemosph.run.boundaries.moving import MovingWalls
from hemosph.run.boundaries.outlet import Outlet
from hemosph.run.boundaries.valves import ValvedInlet, ValvedOutlet
from hemosph.run.boundaries.walls import WallSet

__all__ = ["REGISTRY", "Boundary", "Changes", "MovingWalls", "OpeningBoundary", "WallSet", "build", "register"]

REGISTRY: dict[str, type[Boundary]] = {
    "static": WallSet,
    "moving": MovingWalls,
    "inlet": Inlet,
    "outlet": Outlet,
    "valved_inlet": ValvedInlet,
    "valved_outlet": ValvedOutlet,
}
for _name, _cls in REGISTRY.items():
    _cls.name = _name


def register(name: str):
    """Class decorator: add a boundary kind to :data:`REGISTRY` under ``name`` (which must be new)."""

    def add(cls: type[Boundary]) -> type[Boundary]:
        if name in REGISTRY:
            raise ValueError(f"boundary kind {name!r} is registered already ({REGISTRY[name].__name__})")
        REGISTRY[name] = cls
        cls.name = name
        return cls

    return add


def build(sim, walls: str = "static") -> list[Boundary]:
    """The boundaries of ``sim``: the wall set of kind ``walls``, then one per opening in ``sim.openings``."""
    if walls not in REGISTRY:
        raise ValueError(f"unknown wall set kind {walls!r}; registered: {', '.join(sorted(REGISTRY))}")
    return [REGISTRY[walls](sim), *(REGISTRY[op.boundary or KIND_NAMES[op.kind]](sim, op) for op in sim.openings)]
