"""FMU components of the robotic-fish co-simulation.

Each component folder (``plant``, ``controller``, ``flowfield``) has the same shape:

- ``model.py``: the pure model (numpy only, no FMI), a :class:`~fmus.common.component.Component`;
- ``fmu.py``: the thin pythonfmu wrapper, a :class:`~fmus.common.slave.ComponentSlave` naming that model;
- ``README.md``: the equations and the interface, in short (the full text is in ``docs/``).

Code inside a component uses relative imports only: the build ships each component as a package of its
own name inside its FMU (see :mod:`fmus.build`), so the same files import both here and there.
"""
