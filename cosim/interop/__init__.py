"""The system in other formats and other engines.

:mod:`~cosim.interop.ssp` a scenario variant as an SSP 1.0 archive and an archive read back as a scenario
(``cosim/data/ssp_master.xsd``), :mod:`~cosim.interop.container` the whole system as one container FMU,
:mod:`~cosim.interop.engines` an exported system run in libcosim or ECOS.
"""
