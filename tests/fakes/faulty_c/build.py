"""Build ``Faulty.fmu`` (``faulty.c``, a C FMU that hangs, crashes or fails on request) with gcc."""

from __future__ import annotations

import zipfile
from pathlib import Path

from ..c_fmu import compile_fmu_binary

HERE = Path(__file__).resolve().parent
MODEL_IDENTIFIER = "Faulty"
GUID = "{5b0e8f0a-7d4c-4c1e-9a57-faulty000001}"  # as in faulty.c

#: (name, causality, variability, unit, start, description), in value-reference order (faulty.c's enum).
VARIABLES = (
    ("y", "output", "continuous", "s", 0.0, "Own time."),
    ("u", "input", "continuous", "m", 0.0, "Ignored."),
    (
        "hang_at",
        "parameter",
        "fixed",
        "s",
        -1.0,
        "doStep never returns from the step from this time on (negative: never).",
    ),
    (
        "crash_at",
        "parameter",
        "fixed",
        "s",
        -1.0,
        "doStep writes through a null pointer from this time on (negative: never).",
    ),
    ("error_at", "parameter", "fixed", "s", -1.0, "doStep returns fmi2Error from this time on (negative: never)."),
    ("hang_in_init", "parameter", "fixed", "1", 0.0, "Positive: fmi2ExitInitializationMode never returns."),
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
            'description="Fails on purpose: hangs, crashes or returns fmi2Error (test fake)." '
            'generationTool="robofish-cosim tests/fakes/faulty_c" variableNamingConvention="structured">',
            f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true"/>',
            '  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit><Unit name="m"><BaseUnit m="1"/></Unit>'
            '<Unit name="1"/></UnitDefinitions>',
            '  <LogCategories><Category name="logAll"/></LogCategories>',
            "  <ModelVariables>",
            *rows,
            "  </ModelVariables>",
            '  <ModelStructure><Outputs><Unknown index="1" dependencies=""/></Outputs></ModelStructure>',
            "</fmiModelDescription>",
            "",
        ]
    )


def build(out_dir: Path) -> Path:
    """Compile and pack ``<out_dir>/Faulty.fmu``; gcc and fmpy's ``c-code`` headers are needed."""
    out_dir = Path(out_dir)
    binary = out_dir / "faulty_c" / f"{MODEL_IDENTIFIER}.so"
    compile_fmu_binary(HERE / "faulty.c", binary, "tests/fakes/faulty_c")
    fmu = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description())
        z.write(binary, f"binaries/linux64/{MODEL_IDENTIFIER}.so")
        z.write(HERE / "faulty.c", "sources/faulty.c")
    return fmu
