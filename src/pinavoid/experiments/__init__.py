"""Experiments over many runs: :mod:`compare` (every strategy on one scene) and :mod:`sweep` (a grid of scenario
parameters × strategies on Dask). Both build each run from a scenario with :func:`~pinavoid.build_simulation`."""
