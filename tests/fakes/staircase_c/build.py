"""Build ``Staircase.fmu`` (``staircase.c``, a C FMU that ends the simulation itself) with gcc."""

from __future__ import annotations

import zipfile
from pathlib import Path

from ..c_fmu import compile_fmu_binary

HERE = Path(__file__).resolve().parent
MODEL_IDENTIFIER = "Staircase"
GUID = "{0c6f7d52-3b7e-4b8e-9d0b-5a1cca5e0001}"  # as in staircase.c

#: (name, causality, variability, unit, start, description), in value-reference order (staircase.c's enum).
VARIABLES = (
    ("level", "output", "discrete", "1", 1.0, "1 at the start, one more at every period."),
    ("clock", "output", "continuous", "s", 0.0, "The FMU's own time: the end of the last step, or where it ended."),
    ("period", "parameter", "fixed", "s", 1.0, "Time between two steps of the staircase."),
    ("end_level", "parameter", "fixed", "1", 10.0, "The level at which the FMU ends the simulation."),
)


def model_description() -> str:
    rows = []
    for vr, (name, causality, variability, unit, start, description) in enumerate(VARIABLES):
        initial = ' initial="exact"' if causality == "output" else ""
        rows.append(
            f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" '
            f'variability="{variability}"{initial} description="{description}">'
            f'<Real unit="{unit}" start="{start!r}"/></ScalarVariable>'
        )
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            f'<fmiModelDescription fmiVersion="2.0" modelName="{MODEL_IDENTIFIER}" guid="{GUID}" '
            'description="A staircase that ends the simulation itself at a given level (test fake)." '
            'generationTool="robofish-cosim tests/fakes/staircase_c" variableNamingConvention="structured">',
            f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true"/>',
            '  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit><Unit name="1"/></UnitDefinitions>',
            '  <LogCategories><Category name="logAll"/></LogCategories>',
            "  <ModelVariables>",
            *rows,
            "  </ModelVariables>",
            '  <ModelStructure><Outputs><Unknown index="1" dependencies=""/><Unknown index="2" dependencies=""/>'
            "</Outputs></ModelStructure>",
            "</fmiModelDescription>",
            "",
        ]
    )


def build(out_dir: Path) -> Path:
    """Compile and pack ``<out_dir>/Staircase.fmu``; gcc and fmpy's ``c-code`` headers are needed."""
    out_dir = Path(out_dir)
    binary = out_dir / "staircase_c" / f"{MODEL_IDENTIFIER}.so"
    compile_fmu_binary(HERE / "staircase.c", binary, "tests/fakes/staircase_c")
    fmu = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description())
        z.write(binary, f"binaries/linux64/{MODEL_IDENTIFIER}.so")
        z.write(HERE / "staircase.c", "sources/staircase.c")
    return fmu
