"""A scenario run: from the validated file to results on disk.

:mod:`~cosim.simulation.system` builds a scenario variant's runnable system (command-line overrides, the
components, their connections and set-point segments), :mod:`~cosim.simulation.run` runs the variants and
writes their results (:func:`~cosim.simulation.run.run_scenario`, the importable API),
:mod:`~cosim.simulation.master` is its command line (``python -m cosim.master``, ``robofish run``).
"""
