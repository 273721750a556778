"""FMU components of the robotic-fish co-simulation.

Each component folder (``plant``, ``controller``, ``flowfield``) has the same shape:

- ``model.py``: the pure model (numpy only, no FMI), a :class:`~fmus.common.component.Component`;
- ``fmu.py``: the thin pythonfmu wrapper, a :class:`~fmus.common.slave.ComponentSlave` naming that model;
- ``README.md``: the equations and the interface, in short (the full text is in ``docs/``).

Code inside a component uses relative imports only: the build ships each component as a package of its
own name inside its FMU (see :mod:`fmus.build`), so the same files import both here and there.
"""

#: Our components: folder name -> FMU model name (the FMU's file name and entry class; the pure model is the
#: class ``<FMU model name>Model`` in ``fmus/<folder>/model.py``). The one map of them: the build, the scenario
#: loader, the benchmarks and the tests read it.
COMPONENTS = {"plant": "FishPlant", "controller": "FishController", "flowfield": "FlowField"}


def model_reference(component: str) -> str:
    """The pure model of one of :data:`COMPONENTS` as a scenario's ``"model"`` key names it.

    Parameters
    ----------
    component : str
        ``"plant"``, ``"controller"`` or ``"flowfield"``.

    Returns
    -------
    str
        ``"fmus.<component>.model:<FMU model name>Model"``, e.g. ``"fmus.plant.model:FishPlantModel"``.
    """
    return f"fmus.{component}.model:{COMPONENTS[component]}Model"
