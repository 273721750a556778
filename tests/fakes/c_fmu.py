"""What the C test FMUs share: compiling an FMI 2.0 source into a linux64 shared library with gcc (with the
shared FMI functions of ``fmi2_fake.h``), their model description if all their variables are Real, the packing."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path


def compile_fmu_binary(source: Path, binary: Path, what: str, include_dirs: tuple[Path, ...] = ()) -> None:
    """Compile ``source`` to ``binary`` against fmpy's ``c-code`` FMI headers, :data:`SHARED_HEADER` (and
    ``include_dirs``), warnings as errors. ``what`` names the test FMU in the errors (no linux64 platform, no
    gcc, a failed compile)."""
    import fmpy

    if fmpy.platform != "linux64":
        raise RuntimeError(f"the C test FMU is built for linux64 only, not {fmpy.platform}")
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError(f"gcc is needed to build the C test FMU ({what})")
    binary.parent.mkdir(parents=True, exist_ok=True)
    headers = Path(fmpy.__file__).parent / "c-code"
    cmd = [gcc, "-shared", "-fPIC", "-O2", "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-Wall", "-Wextra", "-Werror"]
    cmd += [
        f"-I{headers}",
        f"-I{SHARED_HEADER.parent}",
        *(f"-I{d}" for d in include_dirs),
        str(source),
        "-o",
        str(binary),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"gcc failed: {proc.stderr}")


#: The FMI 2.0 functions and the instance head the C test FMUs share (each source includes it once).
SHARED_HEADER = Path(__file__).resolve().parent / "fmi2_fake.h"


def real_model_description(
    identifier: str, guid: str, description: str, folder: str, units: str, variables: tuple, outputs: str
) -> str:
    """The modelDescription.xml of a C test FMU whose variables are all Real.

    ``variables``: (name, causality, variability, unit, start, description), in value-reference order;
    ``units``: the UnitDefinitions' content; ``outputs``: the ModelStructure's Outputs content; ``folder``:
    the fake's folder, for the generation tool.
    """
    rows = []
    for vr, (name, causality, variability, unit, start, text) in enumerate(variables):
        initial = ' initial="exact"' if causality == "output" else ""
        rows.append(
            f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" '
            f'variability="{variability}"{initial} description="{text}">'
            f'<Real unit="{unit}" start="{start!r}"/></ScalarVariable>'
        )
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            f'<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{guid}" '
            f'description="{description}" '
            f'generationTool="robofish-cosim {folder}" variableNamingConvention="structured">',
            f'  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>',
            f"  <UnitDefinitions>{units}</UnitDefinitions>",
            '  <LogCategories><Category name="logAll"/></LogCategories>',
            "  <ModelVariables>",
            *rows,
            "  </ModelVariables>",
            f"  <ModelStructure><Outputs>{outputs}</Outputs></ModelStructure>",
            "</fmiModelDescription>",
            "",
        ]
    )


def pack_fmu(fmu: Path, identifier: str, xml: str | bytes, binary: Path, sources: dict[str, str | Path]) -> Path:
    """Write the FMU archive ``fmu``: its model description, linux64 binary, the shared header and ``sources``
    (name in sources/ -> file, or its text)."""
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.write(binary, f"binaries/linux64/{identifier}.so")
        z.write(SHARED_HEADER, f"sources/{SHARED_HEADER.name}")
        for name, source in sources.items():
            if isinstance(source, Path):
                z.write(source, f"sources/{name}")
            else:
                z.writestr(f"sources/{name}", source)
    return fmu
