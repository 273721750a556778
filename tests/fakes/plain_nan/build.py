"""Build ``PlainNan.fmu`` (y in metres, so it connects to the gain's input), and ``PlainGhost.fmu``: the same
FMU whose model description declares one more output, ``ghost`` (value reference 999), that the Python class
never registered."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path
from typing import Callable

HERE = Path(__file__).resolve().parent

UNITS = '<UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions>'
GHOST = (
    '<ScalarVariable name="ghost" valueReference="999" causality="output" variability="continuous" '
    'initial="exact"><Real start="0.0"/></ScalarVariable>'
)


def _rewrite(src: Path, dst: Path, edit: Callable[[str], str]) -> Path:
    """``dst``: ``src`` with its modelDescription.xml passed through ``edit``."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for info in zi.infolist():
            data = zi.read(info)
            if info.filename == "modelDescription.xml":
                data = edit(data.decode("utf-8")).encode("utf-8")
            zo.writestr(info, data)
    return dst


def _with_unit(text: str) -> str:
    # pythonfmu 0.7.0 writes no units: add metres to y (UnitDefinitions follows CoSimulation)
    text, n = re.subn(r"(<CoSimulation [^>]*/>)", r"\1" + UNITS, text)
    text, m = re.subn(r'(<ScalarVariable name="y"[^>]*>\s*)<Real/>', r'\1<Real unit="m"/>', text)
    assert n == m == 1, "pythonfmu's model description changed"
    return text


def build(out_dir: Path) -> Path:
    """``<out_dir>/PlainNan.fmu``."""
    from pythonfmu import FmuBuilder

    raw = out_dir / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    return _rewrite(Path(FmuBuilder.build_FMU(HERE / "PlainNan.py", dest=raw)), out_dir / "PlainNan.fmu", _with_unit)


def build_ghost(out_dir: Path) -> Path:
    """``<out_dir>/PlainGhost.fmu``: PlainNan.fmu with ``ghost`` added to its model description only."""

    def add_ghost(text: str) -> str:
        assert text.count("</ModelVariables>") == 1
        return text.replace("</ModelVariables>", GHOST + "</ModelVariables>")

    return _rewrite(build(out_dir / "plain"), out_dir / "PlainGhost.fmu", add_ghost)
