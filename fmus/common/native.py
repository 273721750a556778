"""Compiled twins of a component's hot paths: a C source beside the Python module, built into a shared library and
called through :mod:`ctypes`.

A twin computes the same doubles as the Python it shadows (the same operations in the same order, compiled
without fused multiply-add and with the C library's ``sin``/``cos``, as :mod:`math` calls them: :data:`FLAGS`),
so a run has the same numbers with or without it; the component's tests hold the two to equality. The Python
path stays the reference and the fallback: where no library can be had (no C compiler, another platform, or
``ROBOFISH_NATIVE=0``) the component runs in Python, slower.

Where the library comes from:

- an FMU built on a machine with a C compiler carries it beside the component's modules (``fmus/build.py``
  compiles every ``*_native.c`` of the component into the staged package); inside an FMU nothing is compiled;
- from a source checkout it is compiled on first use into ``$ROBOFISH_NATIVE_DIR``, else ``build/native`` of the
  checkout, else a user cache; its file name carries the digest of the source and the flags, so an edited source
  is never run from a stale library.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

#: Compiler flags: results equal to Python's floats (no contraction into fused multiply-add, no builtin folding of
#: sin and cos into sincos; fast-math is off by default).
FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-builtin")
_SUFFIX = {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")


def library_name(source: Path) -> str:
    """The library's file name: the source's stem and a digest of its text, the flags and the machine."""
    h = hashlib.sha256(Path(source).read_bytes())
    h.update(" ".join(FLAGS).encode())
    h.update(f"{sys.platform}-{platform.machine()}".encode())
    return f"_{Path(source).stem}_{h.hexdigest()[:16]}{_SUFFIX}"


def cache_dir() -> Path:
    """Where a source checkout keeps its compiled libraries (see the module docstring)."""
    if os.environ.get("ROBOFISH_NATIVE_DIR"):
        return Path(os.environ["ROBOFISH_NATIVE_DIR"])
    repo = Path(__file__).resolve().parents[2]
    if (repo / "pyproject.toml").is_file():
        return repo / "build" / "native"
    return Path.home() / ".cache" / "robofish-cosim" / "native"


def compiler() -> str | None:
    """The C compiler: ``$CC``, else ``cc`` or ``gcc`` on the path; None without one."""
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def compile_library(source: Path, out_dir: Path) -> Path:
    """Compile ``source`` into ``out_dir / library_name(source)`` (atomic: concurrent builds never share a file).

    Raises
    ------
    RuntimeError
        No C compiler, or the compile failed (its first lines of error in the message).
    """
    cc = compiler()
    if cc is None:
        raise RuntimeError(f"no C compiler (set CC, or install cc/gcc) to build {Path(source).name}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / library_name(source)
    fd, partial = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".partial", dir=out_dir)
    os.close(fd)
    try:
        done = subprocess.run([cc, *FLAGS, "-o", partial, str(source), "-lm"], capture_output=True, text=True)
        if done.returncode != 0:
            head = " ".join(done.stderr.strip().splitlines()[:3])
            raise RuntimeError(f"{cc} could not compile {Path(source).name}: {head}")
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    return target


@lru_cache(maxsize=None)
def _load(source: str, compile_missing: bool) -> tuple[ctypes.CDLL | None, str]:
    src = Path(source)
    name = library_name(src)
    for folder in (src.parent, cache_dir()):
        if (folder / name).is_file():
            try:
                return ctypes.CDLL(str(folder / name)), f"compiled ({folder / name})"
            except OSError as exc:
                return None, f"Python ({folder / name} does not load: {exc})"
    if not compile_missing:
        return None, f"Python (no {name} beside {src.name})"
    try:
        path = compile_library(src, cache_dir())
        return ctypes.CDLL(str(path)), f"compiled ({path})"
    except (RuntimeError, OSError) as exc:
        return None, f"Python ({exc})"


def load(source: Path, compile_missing: bool) -> tuple[ctypes.CDLL | None, str]:
    """The compiled twin of ``source`` and how the component runs: ``(library, "compiled (<path>)")``, or
    ``(None, "Python (<why>)")``.

    Parameters
    ----------
    source : Path
        The C source (``*_native.c``) beside the component's modules.
    compile_missing : bool
        Compile it into :func:`cache_dir` when no library is found (from a source checkout; never inside an FMU).
    """
    if os.environ.get("ROBOFISH_NATIVE", "1") == "0":
        return None, "Python (ROBOFISH_NATIVE=0)"
    return _load(str(Path(source).resolve()), compile_missing)
