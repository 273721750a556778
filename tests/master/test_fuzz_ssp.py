"""Property-based fuzzing of SSP archives: mutations of an exported steady.json (members dropped, renamed,
replaced, cut short, XML bytes flipped or markup inserted, bombs added, the archive itself cut) end in
``--check`` with exit status 0 or 2 and nothing but ``error:`` lines, never a traceback or a hang."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.interop import ssp
from cosim.simulation.master import main
from tests.master.test_fuzz import FUZZ, LIMIT, SCALE
from tests.master.test_hostile import time_limit

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.fmu

SNIPPETS = [
    '<!DOCTYPE x [<!ENTITY e "aaaaaaaaaa"><!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;">]>',
    "&f;",
    '<!DOCTYPE x SYSTEM "file:///etc/passwd">',
    "<ssd:Component/>",
    '"',
    "<",
    "]]>",
    "\0",
    'name="x"',
    'source="../../etc/passwd"',
]
NAMES = st.one_of(
    st.text(max_size=20),
    st.sampled_from(["../x", "/abs/x", "a/../../b", "C:/x", "resources/", "SystemStructure.ssd", "x\0y", "a" * 300]),
)


@pytest.fixture(scope="module")
def archive(build_fmu, fmu_dir, tmp_path_factory) -> tuple[dict[str, bytes], Path]:
    for component in ("plant", "controller", "flowfield"):
        build_fmu(component)
    path = ssp.export(
        REPO / "steady.json", "PM", tmp_path_factory.mktemp("ssp") / "s.ssp", fmu_dir=fmu_dir, stream=io.StringIO()
    )
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}, fmu_dir


@st.composite
def mutated(draw, members: dict[str, bytes]) -> tuple[dict[str, bytes], int | None]:
    files = dict(members)
    for _ in range(draw(st.integers(1, 3))):
        name = draw(st.sampled_from(sorted(files))) if files else None
        action = draw(st.sampled_from(["drop", "rename", "bytes", "cut", "flip", "markup", "zeros"]))
        if name is None or action == "zeros":
            files[f"resources/z{len(files)}.bin"] = bytes(draw(st.sampled_from([0, 2**19, 3 * 2**20])))
        elif action == "drop":
            files.pop(name)
        elif action == "rename":
            files[draw(NAMES)] = files.pop(name)
        elif action == "bytes":
            files[name] = draw(st.binary(max_size=200))
        elif action == "cut":
            files[name] = files[name][: draw(st.integers(0, max(len(files[name]) - 1, 0)))]
        else:
            xml = [n for n in files if n.endswith((".ssd", ".ssv"))]
            if not xml:
                continue
            target = draw(st.sampled_from(sorted(xml)))
            data = bytearray(files[target])
            at = draw(st.integers(0, len(data)))
            if action == "flip" and data:
                at = min(at, len(data) - 1)
                data[at] = draw(st.integers(0, 255))
            else:
                data[at:at] = draw(st.one_of(st.sampled_from(SNIPPETS), st.text(max_size=10))).encode("utf-8")
            files[target] = bytes(data)
    cut = draw(st.one_of(st.none(), st.integers(0, 4000)))  # the archive itself cut at a byte
    return files, cut


@settings(max_examples=25 * SCALE, **FUZZ)
@given(data=st.data())
def test_mutated_archives_end_in_a_clean_message_or_a_clean_check(data, archive, tmp_path_factory, capsys):
    members, fmu_dir = archive
    files, cut = data.draw(mutated(members))
    path = tmp_path_factory.mktemp("f") / "m.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in files.items():
            try:
                z.writestr(name, content)
            except (ValueError, IndexError):  # a name zipfile itself refuses to write (a NUL byte, "")
                continue
    if cut is not None:
        path.write_bytes(path.read_bytes()[:cut])
    with time_limit(LIMIT):
        rc = main([str(path), "--check", "--fmu-dir", str(fmu_dir)])
    err = capsys.readouterr().err
    assert rc in (0, 2), (rc, err)
    assert "Traceback" not in err
    if rc == 2:
        assert err and all(line.startswith("error: ") for line in err.splitlines()), err
