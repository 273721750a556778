"""What a recorded run shows: its metrics, figures and summary.

:mod:`~cosim.analysis.metrics` per set-point segment (speed tracking, phase lag, torques, efficiency),
:mod:`~cosim.analysis.streamed` the same read from the CSV in chunks (flat memory), :mod:`~cosim.analysis.plots`
the PNG figures, :mod:`~cosim.analysis.report` the progress bar, the comparison table and ``summary.json`` with
its provenance. Imports :mod:`cosim.stepping` (the recorded columns) and :mod:`cosim.components`.
"""
