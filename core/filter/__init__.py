"""Live skill estimation: a particle filter over the learner's W_hat (paper Sec. 3.2).

:class:`ParticleFilter` is the filter, :class:`FilterSettings` its tuning and
:class:`FilterEstimate` what it reports after each trial; the numba kernels are in
:mod:`core.filter.kernels`, the generator they draw from in :mod:`core.random`.
"""
from core.filter.particle import FilterEstimate, FilterSettings, ParticleFilter

__all__ = ["FilterEstimate", "FilterSettings", "ParticleFilter"]
