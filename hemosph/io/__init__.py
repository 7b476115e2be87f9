"""I/O layer: the tracked-particle store (Recorder, Store, checkpoints) and its exports.

Reading a store loads no numba: this layer imports only the configuration layer's plain data.
"""
