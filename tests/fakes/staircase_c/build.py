"""Build ``Staircase.fmu`` (``staircase.c``, a C FMU that ends the simulation itself) with gcc."""

from __future__ import annotations

from pathlib import Path

from ..c_fmu import compile_fmu_binary, pack_fmu, real_model_description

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
    return real_model_description(
        MODEL_IDENTIFIER,
        GUID,
        "A staircase that ends the simulation itself at a given level (test fake).",
        "tests/fakes/staircase_c",
        '<Unit name="s"><BaseUnit s="1"/></Unit><Unit name="1"/>',
        VARIABLES,
        '<Unknown index="1" dependencies=""/><Unknown index="2" dependencies=""/>',
    )


def build(out_dir: Path) -> Path:
    """Compile and pack ``<out_dir>/Staircase.fmu``; gcc and fmpy's ``c-code`` headers are needed."""
    out_dir = Path(out_dir)
    binary = out_dir / "staircase_c" / f"{MODEL_IDENTIFIER}.so"
    compile_fmu_binary(HERE / "staircase.c", binary, "tests/fakes/staircase_c")
    fmu = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    return pack_fmu(fmu, MODEL_IDENTIFIER, model_description(), binary, {"staircase.c": HERE / "staircase.c"})
