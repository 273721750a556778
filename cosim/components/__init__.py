"""The components the master steps, and the ground everything else stands on.

:mod:`~cosim.components.slaves` puts one interface over a component instance (an FMI 2.0 FMU through fmpy,
or a pure Python model in-process), :mod:`~cosim.components.slaves3` an FMI 3.0 FMU behind it and the choice
between the two, :mod:`~cosim.components.worker` an FMU in a worker process, :mod:`~cosim.components.watchdog`
bounded calls, :mod:`~cosim.components.archive` the limits on the zip archives (FMUs, SSP) opened. Imports
nothing else of :mod:`cosim`.
"""
