"""Build ``Faulty.fmu`` (``faulty.c``, a C FMU that hangs, crashes or fails on request) with gcc."""

from __future__ import annotations

from pathlib import Path

from ..c_fmu import compile_fmu_binary, pack_fmu, real_model_description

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
    return real_model_description(
        MODEL_IDENTIFIER,
        GUID,
        "Fails on purpose: hangs, crashes or returns fmi2Error (test fake).",
        "tests/fakes/faulty_c",
        '<Unit name="s"><BaseUnit s="1"/></Unit><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="1"/>',
        VARIABLES,
        '<Unknown index="1" dependencies=""/>',
    )


def build(out_dir: Path) -> Path:
    """Compile and pack ``<out_dir>/Faulty.fmu``; gcc and fmpy's ``c-code`` headers are needed."""
    out_dir = Path(out_dir)
    binary = out_dir / "faulty_c" / f"{MODEL_IDENTIFIER}.so"
    compile_fmu_binary(HERE / "faulty.c", binary, "tests/fakes/faulty_c")
    fmu = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    return pack_fmu(fmu, MODEL_IDENTIFIER, model_description(), binary, {"faulty.c": HERE / "faulty.c"})
