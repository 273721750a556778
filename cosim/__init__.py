"""Co-simulation master for the robotic-fish FMUs.

Read it by role, as libcosim's headers are grouped:

- :mod:`cosim.slaves`: one interface over an FMU instance (through fmpy) or a pure Python model;
- :mod:`cosim.scenario`: loading and validating a scenario file;
- :mod:`cosim.system`: a validated scenario's runnable system per variant, and its set-point segments;
- :mod:`cosim.algorithm`: stepping (Jacobi, Gauss-Seidel, multi-rate, events);
- :mod:`cosim.recorder`: observers that stream results to disk;
- :mod:`cosim.metrics`, :mod:`cosim.plots`: what a run is judged by;
- :mod:`cosim.run`: :func:`~cosim.run.run_scenario`, the importable API;
- :mod:`cosim.report`: the progress bar, the comparison table and ``summary.json`` with its provenance;
- :mod:`cosim.master`: the command line;
- :mod:`cosim.ssp`: a scenario variant as an SSP 1.0 archive, and an archive read back as a scenario.
"""
