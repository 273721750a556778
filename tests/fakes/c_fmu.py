"""What the C test FMUs share: compiling an FMI 2.0 source into a linux64 shared library with gcc."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path


def compile_fmu_binary(source: Path, binary: Path, what: str, include_dirs: tuple[Path, ...] = ()) -> None:
    """Compile ``source`` to ``binary`` against fmpy's ``c-code`` FMI headers (and ``include_dirs``), warnings as
    errors. ``what`` names the test FMU in the errors (no linux64 platform, no gcc, a failed compile)."""
    import fmpy

    if fmpy.platform != "linux64":
        raise RuntimeError(f"the C test FMU is built for linux64 only, not {fmpy.platform}")
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError(f"gcc is needed to build the C test FMU ({what})")
    binary.parent.mkdir(parents=True, exist_ok=True)
    headers = Path(fmpy.__file__).parent / "c-code"
    cmd = [gcc, "-shared", "-fPIC", "-O2", "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-Wall", "-Wextra", "-Werror"]
    cmd += [f"-I{headers}", *(f"-I{d}" for d in include_dirs), str(source), "-o", str(binary)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"gcc failed: {proc.stderr}")
