"""Fitting the HML model's parameters to participants' sessions (docs/fitting.md).

- :mod:`sessions.fit.objective`: the data prepared for the kernel and the objectives f_RE, f_SoT, f_TE;
- :mod:`sessions.fit.nsga`: two-phase NSGA-II (pymoo, the ``fit`` extra), resampling, selection rule;
- :mod:`sessions.fit.preset`: fitted and mean models as preset files with provenance;
- :mod:`sessions.fit.run`: the ``fit`` command's work, on Dask or local threads.
"""
