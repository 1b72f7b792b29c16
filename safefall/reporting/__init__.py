"""What a controller achieved: test cases, validation falls, sweeps, rubric, figures.

* ``evaluate``: a controller on the nine test cases (4.2) or any falls, to results.json;
* ``rubric``: the computed E1-E6 of section 4.2;
* ``validation``: head-hit rates on training-distribution falls (``python -m safefall.reporting.validation``);
* ``sweeps``: the 1,728-fall generalisation sweep;
* ``plots``: impact bars, learning curves, polar figures (``python -m safefall.reporting.plots``);
* ``render``: videos of a fall.
"""
