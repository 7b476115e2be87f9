"""Configuration layer: the scene's dataclasses, TOML load/dump and validation, particle kinds.

Plain Python and numpy only (no numba): every other layer, the store readers and the analysis may import it.
"""
