"""The per-particle outputs: one record per column the solver writes about a particle (plain data, no numba).

Contract
--------
:data:`FIELDS` holds one :class:`Field` per per-particle column of a store, in the order the samples and
frames list them.  Everything about such a column is read from here:

* the producer: :meth:`hemosph.run.solver.Simulation.sample_arrays` writes the :func:`sampled` fields and
  :meth:`~hemosph.run.solver.Simulation.snapshot_arrays` the :func:`frame_fields`, each read from the
  ``Particles`` array named by :attr:`Field.attr` (``step`` and ``t`` from the solver's clock);
  :data:`PARTICLE_ARRAYS` are the float arrays those fields need on ``Particles``;
* the store: column units (``hemosph.io.store.SAMPLE_UNITS`` / the manifest's ``units``) and the columns
  every frame must have (``FRAME_COLUMNS``);
* the exports: ``long_name`` / ``units`` and the CF attributes (:attr:`Field.cf`, :attr:`Field.cf_name`) of
  ``hemosph.io.export.to_xarray``; ``to_vtk`` writes every numeric column as VTK data (frames and samples
  as point data, the particles table as cell data of the pathlines) unless :attr:`Field.vtk` is False;
* the testing helpers (``hemosph.app.testing``): the synthetic stores' units and columns.

Tables (:attr:`Field.tables`): ``samples`` (one row per tracked particle per sample), ``frames`` (every
particle of a snapshot), ``particles`` (one row per particle: final values).  A field is *sampled* when it
is in ``samples`` or ``frames`` and *final* when it is in ``particles``.  The store adds ``step`` and ``t`` to
every frame row itself.

A new per-particle output is one :class:`Field` here plus the code that computes it (a ``Particles`` array
needs its slot on :class:`hemosph.setup.particles.Particles` as well; see that module).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Field", "FIELDS", "BY_NAME", "UNITS", "LONG_NAMES", "PARTICLE_ARRAYS", "sampled", "frame_fields",
           "final_fields", "in_table"]

TABLES = ("samples", "frames", "particles")


@dataclass(frozen=True)
class Field:
    """One per-particle column (see the module docstring)."""

    name: str  # column name in the store
    units: str  # SI unit as written in the manifest; "" for a count, an id, a code or a name
    long_name: str  # what it is, for the exports (CF long_name)
    tables: tuple  # the tables that hold it: "samples", "frames", "particles"
    dtype: str = "float64"  # numpy dtype of the column as the producer writes it
    attr: str = ""  # the Particles array the solver reads it from; "" when it is not a Particles array
    cf_name: str = ""  # variable name in the CF export ("" : the column name)
    cf: tuple = ()  # extra CF attributes of the xarray variable, ((key, value), ...)
    vtk: bool = True  # written by to_vtk (numeric columns)

    @property
    def sampled(self) -> bool:
        return "samples" in self.tables or "frames" in self.tables

    @property
    def final(self) -> bool:
        return "particles" in self.tables


_S, _F, _P = "samples", "frames", "particles"

FIELDS: tuple[Field, ...] = (
    Field("id", "", "particle id", (_S, _F, _P), "int64", attr="id", cf=(("cf_role", "trajectory_id"),)),
    Field("step", "", "solver step", (_S,), "int64"),
    Field("t", "s", "simulated time since the start of the run", (_S,), cf_name="time",
          cf=(("standard_name", "time"), ("axis", "T"))),
    Field("kind", "", "particle kind (fluid, wall, ghost, inlet, outlet)", (_F,), "int8", attr="kind"),
    Field("x", "m", "x position", (_S, _F), attr="x", cf=(("axis", "X"),)),
    Field("y", "m", "y position", (_S, _F), attr="y", cf=(("axis", "Y"),)),
    Field("u", "m/s", "x velocity", (_S, _F), attr="u"),
    Field("v", "m/s", "y velocity", (_S, _F), attr="v"),
    Field("p", "Pa", "pressure", (_S, _F), attr="p"),
    Field("rho", "kg/m^3", "density", (_S, _F), attr="rho"),
    Field("age", "s", "residence time in the fluid region", (_S,), attr="age"),
    Field("tau", "Pa", "scalar shear stress mu sqrt(2 D':D') (D' the traceless strain rate)", (_S,), attr="tau"),
    Field("omega", "1/s", "vorticity", (_S,), attr="omega"),
    Field("sacc", "Pa s", "accumulated shear stress, integral of tau dt", (_S,), attr="sacc"),
    Field("dose", "Pa^(2.416/0.785) s", "damage dose, integral of tau^(2.416/0.785) dt", (_S,), attr="dose"),
    Field("t_above_1", "s", "time above the first shear-stress threshold", (_S,), attr="above1"),
    Field("t_above_2", "s", "time above the second shear-stress threshold", (_S,), attr="above2"),
    Field("m", "kg/m", "mass per unit depth", (_F, _P), attr="m"),
    Field("origin", "", "where the particle came from: initial, inlet or outlet", (_P,), "str"),
    Field("birth_t", "s", "time the particle was first seen", (_P,)),
    Field("birth_x", "m", "x position when first seen", (_P,)),
    Field("birth_y", "m", "y position when first seen", (_P,)),
    Field("exit_t", "s", "time the particle left the fluid region (NaN: still inside)", (_P,)),
    Field("exit_opening", "", "opening the particle left through (-1: none)", (_P,), "int16"),
    Field("final_age", "s", "residence time when last seen", (_P,)),
    Field("final_sacc", "Pa s", "accumulated shear stress when last seen", (_P,)),
    Field("final_dose", "Pa^(2.416/0.785) s", "damage dose when last seen", (_P,)),
)

BY_NAME: dict[str, Field] = {f.name: f for f in FIELDS}
#: column -> SI unit, for every field that has one
UNITS: dict[str, str] = {f.name: f.units for f in FIELDS if f.units}
#: column -> long name
LONG_NAMES: dict[str, str] = {f.name: f.long_name for f in FIELDS}


def in_table(table: str) -> tuple[Field, ...]:
    """The fields of one table (``samples``, ``frames`` or ``particles``), in schema order."""
    if table not in TABLES:
        raise ValueError(f"table must be one of {TABLES}, got {table!r}")
    return tuple(f for f in FIELDS if table in f.tables)


def sampled() -> tuple[Field, ...]:
    """The columns of a samples row, in order (what ``Simulation.sample_arrays`` writes)."""
    return in_table(_S)


def frame_fields() -> tuple[Field, ...]:
    """The columns of a frame row the producer gives (the store adds ``step`` and ``t``)."""
    return in_table(_F)


def final_fields() -> tuple[Field, ...]:
    """The columns of the particles table."""
    return in_table(_P)


#: the float64 ``Particles`` arrays the sampled and frame fields are read from
PARTICLE_ARRAYS: tuple[str, ...] = tuple(dict.fromkeys(
    f.attr for f in FIELDS if f.attr and f.sampled and f.dtype == "float64"))
