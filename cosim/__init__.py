"""Co-simulation master for the robotic-fish FMUs, and the host tools that drive the models.

Read it by role, as libcosim's headers are grouped (the README's "What is where" has the same cut):

- the command line: :mod:`cosim.cli` (``robofish COMMAND``: the one parser, signal handler and exit-status
  table), :mod:`cosim.master` (``robofish run``);
- a run: :mod:`cosim.run` (:func:`~cosim.run.run_scenario`, the importable API), :mod:`cosim.scenario`
  (loading and validating a scenario file), :mod:`cosim.system` (a validated scenario's runnable system per
  variant, and its set-point segments), :mod:`cosim.ssp` (a variant as an SSP 1.0 archive, and back);
- stepping: :mod:`cosim.algorithm` (Jacobi and Gauss-Seidel behind one protocol, multi-rate, the events hook),
  :mod:`cosim.slaves` (one interface over an FMU instance or a pure Python model), :mod:`cosim.worker` (an FMU
  in a worker process), :mod:`cosim.watchdog` (bounded calls), :mod:`cosim.recorder` (observers that stream
  results to disk);
- results: :mod:`cosim.metrics`, :mod:`cosim.streamed` (the same from the CSV in chunks), :mod:`cosim.plots`,
  :mod:`cosim.report` (the progress bar, the comparison table, ``summary.json`` with its provenance),
  :mod:`cosim.animate`;
- studies and tools: :mod:`cosim.sweep` (:mod:`cosim.sweep_plots`), :mod:`cosim.study`
  (:mod:`cosim.study_plots`), :mod:`cosim.gait_map`, :mod:`cosim.engines` (libcosim, ECOS), :mod:`cosim.bench`,
  :mod:`cosim.robot_table` (the controller's gait table measured on the plant), :mod:`cosim.doc_tables` (the
  docs' tables from the models).

The FMUs (:mod:`fmus`) import nothing from here.
"""
