"""Pure numerics and rules of Curriculum Console: numpy, scipy and numba only.

Nothing here imports Qt, h5py, pyserial or performs file I/O, so every part runs headless,
in worker threads and in batch studies.
"""
