"""Many runs and what they show together: sweeps, the paper's Section 4, the gait map.

:mod:`~cosim.studies.sweep` parameter sweeps on dask (:mod:`~cosim.studies.sweep_guards` their size, scheduler
address and cluster faults; :mod:`~cosim.studies.sweep_plots` their figures), :mod:`~cosim.studies.codekey` the
key of the code a cached point was computed by, :mod:`~cosim.studies.study` the paper's Section 4 reproduced
(:mod:`~cosim.studies.study_plots` its figures), :mod:`~cosim.studies.gait_map` efficiency over the gait shape.
"""
