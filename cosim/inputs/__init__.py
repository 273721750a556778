"""What the master reads: the rules every input is read by, and the scenario file loaded and validated.

:mod:`~cosim.inputs.rules` is the one hardened JSON reader, the one error type and the start-value and value-type
rules that scenarios and sweeps share; :mod:`~cosim.inputs.scenario` loads a scenario file and validates it
(``cosim/data/scenario.schema.json``, then against the components' model descriptions). Imports only
:mod:`cosim.components` (the FMI types, the step timeout's bounds, the archive limits).
"""
