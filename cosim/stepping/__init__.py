"""Stepping and recording: the co-simulation loop and what it writes while it runs.

:mod:`~cosim.stepping.algorithm` initializes a system and steps it (Jacobi or Gauss-Seidel behind one protocol,
multi-rate, the events hook, the stop request), :mod:`~cosim.stepping.recorder` the observers that stream the
results to disk (or hold them in a table), :mod:`~cosim.stepping.folder_lock` one writer per output folder.
Imports :mod:`cosim.components` and :mod:`cosim.inputs`.
"""
