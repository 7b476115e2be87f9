"""Physics layer: numba-compiled kernels, EOS, pair rates, walls, shifting, integrators, neighbour search.

Imports nothing of hemosph but the configuration layer; never the run, io, analysis or application layers.
"""
