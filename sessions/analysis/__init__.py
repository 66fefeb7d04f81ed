"""Analysis of finished sessions as in the paper (docs/analysis.md).

- :mod:`sessions.analysis.data`: session files and the public ``.mat`` data as participants' trials;
- :mod:`sessions.analysis.stats`: SoT curves, trials to SoT thresholds, mixed models (Table 1);
- :mod:`sessions.analysis.ucm`: Uncontrolled Manifold analysis and the phase x group ANOVA;
- :mod:`sessions.analysis.report`: figures like the paper's Figures 3 and 4 and a Markdown report.

pandas and statsmodels come with the ``stats`` extra; importing this package needs neither.
"""
