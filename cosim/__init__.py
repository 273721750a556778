"""Co-simulation master for the robotic-fish FMUs, and the host tools that drive the models.

Divided by role into sub-packages, the ground first: each imports only those before it in this list (the layer
order, checked by tests/framework/test_layers.py; docs/layout.md, and the README's "What is where" has the same cut):

- :mod:`cosim.components`: the components the master steps: one slave interface over an FMU instance (FMI 2.0
  or 3.0) or a pure Python model, an FMU in a worker process, bounded calls, the archive limits;
- :mod:`cosim.inputs`: what the master reads: the one JSON reader and its rules, the scenario file loaded and
  validated;
- :mod:`cosim.stepping`: the co-simulation loop (Jacobi and Gauss-Seidel behind one protocol, multi-rate, the
  events hook) and the observers that stream its results to disk, one writer per output folder;
- :mod:`cosim.analysis`: what a recorded run shows: metrics (also streamed from the CSV in chunks), figures,
  the progress bar, the comparison table and ``summary.json``;
- :mod:`cosim.console`: the command line every tool shares (``robofish COMMAND``: the one parser, signal
  handler and exit-status table);
- :mod:`cosim.interop`: the system as an SSP 1.0 archive and back, as one container FMU, in libcosim and ECOS;
- :mod:`cosim.simulation`: a scenario run: the runnable system per variant,
  :func:`~cosim.simulation.run.run_scenario` (the importable API) and its command line (``robofish run``);
- :mod:`cosim.studies`: many runs together: parameter sweeps, the paper's Section 4, the gait map, the key of
  the code a cached result was computed by;
- :mod:`cosim.tools`: the animation, the bench, the controller's gait table measured on the plant, the docs'
  tables from the models.

The flat module paths of the previous release (``cosim.algorithm``, ``python -m cosim.master``, ...) still
work, through :mod:`cosim.old_paths`, until the next. The FMUs (:mod:`fmus`) import nothing from here.
"""

from . import old_paths as _old_paths

_old_paths.install()
