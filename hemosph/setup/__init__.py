"""Setup layer: polygons, wall/ghost layers and lattice fills; a Scene becomes particles (:mod:`.builders`).

Imports the configuration layer and the physics layer's kernels (support radius) and compiled helpers.
"""
