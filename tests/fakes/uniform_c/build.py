"""Build ``UniformFlow.fmu``, a C FMU with the uniform flow field's interface, from our ``FlowField.fmu``.

The model description is made from FlowField.fmu's own, so the two cannot drift: the variables the uniform
kind uses (``kind``, ``current_u``, ``current_v``, the six positions, velocities and accelerations) are copied
with their names, types, units, causalities, value references and start values, and four are added (``terminate_at``,
``fail_at``, ``steps``, ``still_water``; see ``uniform.c``), with the items of the switch ``kind``.
``variables.h`` gives the C code the same value references, types, Real start values and the value of the kind
``uniform``. gcc compiles ``uniform.c`` against fmpy's FMI 2.0 headers.
"""

from __future__ import annotations

import copy
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from fmus.build import SWITCHES_TOOL, switch_items

from ..c_fmu import compile_fmu_binary, pack_fmu

HERE = Path(__file__).resolve().parent
MODEL_IDENTIFIER = "UniformFlow"

#: The FlowField variables the uniform kind needs.
KEPT = (
    *("kind", "current_u", "current_v", "p0x", "p0y", "p1x", "p1y", "p2x", "p2y", "u0", "v0", "u1", "v1", "u2", "v2"),
    *("ax0", "ay0", "ax1", "ay1", "ax2", "ay2"),  # the water's acceleration: zero in a uniform current
)

#: Added: (name, type, causality, variability, unit, start, description).
EXTRA = (
    (
        "terminate_at",
        "Real",
        "parameter",
        "fixed",
        "s",
        -1.0,
        "End the simulation (fmi2Discard, fmi2Terminated) at the step from this time (negative: never).",
    ),
    (
        "fail_at",
        "Real",
        "parameter",
        "fixed",
        "s",
        -1.0,
        "Return fmi2Error from the step from this time (negative: never).",
    ),
    ("steps", "Integer", "output", "discrete", None, None, "Steps taken."),
    ("still_water", "Boolean", "output", "discrete", None, None, "True if the current is zero."),
)

_TYPE_CODE = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}
#: the switch kind, an Integer: its own code, so the C code tells it from the Integer output steps
_SWITCH_CODE = "E"


def _type_of(sv: ET.Element) -> str:
    return next(child.tag for child in sv if child.tag in _TYPE_CODE)


def model_description(source_xml: bytes) -> tuple[bytes, str]:
    """(modelDescription.xml, variables.h) of UniformFlow from FlowField.fmu's model description."""
    src = ET.fromstring(source_xml)
    svs = src.findall("ModelVariables/ScalarVariable")
    by_name = {sv.get("name"): sv for sv in svs}
    missing = [n for n in KEPT if n not in by_name]
    if missing:
        raise ValueError(f"FlowField.fmu has no {', '.join(missing)}")
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "robofish-cosim/tests/UniformFlow/" + src.get("guid"))) + "}"

    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": MODEL_IDENTIFIER,
            "guid": guid,
            "description": "Uniform current in C with the interface of FlowField.fmu's 'uniform' kind (test fake).",
            "generationTool": "robofish-cosim tests/fakes/uniform_c",
            "variableNamingConvention": "structured",
        },
    )
    ET.SubElement(
        root, "CoSimulation", {"modelIdentifier": MODEL_IDENTIFIER, "canHandleVariableCommunicationStepSize": "true"}
    )
    root.append(copy.deepcopy(src.find("UnitDefinitions")))
    uniform = dict(switch_items(source_xml)["kind"])["uniform"]  # the switch kind's item, as FlowField.fmu has it
    categories = ET.SubElement(root, "LogCategories")
    ET.SubElement(categories, "Category", name="logAll", description="All messages.")
    root.append(copy.deepcopy(src.find("DefaultExperiment")))
    annotations = ET.SubElement(root, "VendorAnnotations")  # the kind's items, as FlowField.fmu lists them
    tool = ET.SubElement(annotations, "Tool", name=SWITCHES_TOOL)
    ET.SubElement(tool, "Switches").append(copy.deepcopy(src.find(".//Switches/Switch[@name='kind']")))
    variables = ET.SubElement(root, "ModelVariables")
    old_index = {sv.get("name"): i for i, sv in enumerate(svs, start=1)}
    new_index: dict[int, int] = {}
    kept = []
    for name in KEPT:
        sv = copy.deepcopy(by_name[name])
        variables.append(sv)
        kept.append(sv)
        new_index[old_index[name]] = len(kept)
    vr = max(int(sv.get("valueReference")) for sv in svs) + 1
    for name, type_, causality, variability, unit, start, description in EXTRA:
        sv = ET.SubElement(
            variables,
            "ScalarVariable",
            {
                "name": name,
                "valueReference": str(vr),
                "description": description,
                "causality": causality,
                "variability": variability,
            },
        )
        attrs = {}
        if unit:
            attrs["unit"] = unit
        if start is not None:
            attrs["start"] = repr(start)
        ET.SubElement(sv, type_, attrs)
        kept.append(sv)
        vr += 1

    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    deps = {u.get("index"): u for u in src.findall("ModelStructure/Outputs/Unknown")}
    for i, sv in enumerate(kept, start=1):
        if sv.get("causality") != "output":
            continue
        unknown = ET.SubElement(outputs, "Unknown", index=str(i))
        source = deps.get(str(old_index.get(sv.get("name"), -1)))
        if source is None:  # the added outputs depend on no input
            unknown.set("dependencies", "")
        elif source.get("dependencies") is not None:
            unknown.set("dependencies", " ".join(str(new_index[int(k)]) for k in source.get("dependencies").split()))
            unknown.set("dependenciesKind", source.get("dependenciesKind"))
        ET.SubElement(initial, "Unknown", index=str(i))
    ET.indent(root)
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)

    count = vr
    types = ["0"] * count
    starts = ["0.0"] * count
    lines = [
        "/* Generated by tests/fakes/uniform_c/build.py from FlowField.fmu's model description. */",
        "#ifndef UNIFORM_VARIABLES_H",
        "#define UNIFORM_VARIABLES_H",
        f'#define MODEL_GUID "{guid}"',
        f"#define VR_COUNT {count}",
        f"#define KIND_UNIFORM {uniform}",
    ]
    for sv in kept:
        n, type_ = int(sv.get("valueReference")), _type_of(sv)
        lines.append(f"#define VR_{sv.get('name')} {n}")
        types[n] = f"'{_SWITCH_CODE if sv.get('name') == 'kind' else _TYPE_CODE[type_]}'"
        start = sv.find(type_).get("start")
        if type_ == "Real" and start is not None:
            starts[n] = repr(float(start))
    lines.append(f"static const char VR_TYPE[VR_COUNT] = {{{', '.join(types)}}};")
    lines.append(f"static const double REAL_START[VR_COUNT] = {{{', '.join(starts)}}};")
    lines.append("#endif")
    return xml, "\n".join(lines) + "\n"


def build(flowfield_fmu: Path, out_dir: Path) -> Path:
    """Compile and pack ``<out_dir>/UniformFlow.fmu``; gcc and fmpy's ``c-code`` headers are needed."""
    with zipfile.ZipFile(flowfield_fmu) as z:
        xml, header = model_description(z.read("modelDescription.xml"))
    out_dir = Path(out_dir)
    work = out_dir / "uniform_c"
    binary = work / "binaries" / "linux64" / f"{MODEL_IDENTIFIER}.so"
    binary.parent.mkdir(parents=True, exist_ok=True)
    (work / "variables.h").write_text(header)
    compile_fmu_binary(HERE / "uniform.c", binary, "tests/fakes/uniform_c", (work,))
    fmu = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    return pack_fmu(fmu, MODEL_IDENTIFIER, xml, binary, {"uniform.c": HERE / "uniform.c", "variables.h": header})
