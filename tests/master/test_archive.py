"""Archive limits: an SSP or an FMU that would expand beyond the limits of cosim.archive is refused with one line
and exit status 2 before a byte of it is extracted; extraction writes only the members a run needs."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest

from cosim.components import archive, slaves
from cosim.interop import ssp
from cosim.simulation.master import main as master_main

REPO = Path(__file__).resolve().parents[2]
SSD = b'<?xml version="1.0"?><ssd:SystemStructureDescription xmlns:ssd="x" name="s" version="1.0"/>'
ZEROS = 64 * 2**20  # deflates about 1000 times: a bomb in small


def _zip(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


@pytest.fixture
def extract_root(tmp_path, monkeypatch) -> Path:
    """The extraction root of this process, empty: what a refused archive must leave so."""
    root = tmp_path / "extract"
    monkeypatch.setenv("ROBOFISH_EXTRACT_DIR", str(root))
    monkeypatch.setattr(slaves, "_OWN", None)  # a process folder of its own below the new root
    return root


def _written(root: Path) -> list[str]:
    # the process folder and its lock may exist (made by another archive earlier); nothing extracted
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and p.name != "owner.lock")


def test_an_ssp_bomb_is_refused_before_anything_is_extracted(tmp_path, extract_root, capsys):
    bomb = _zip(tmp_path / "bomb.ssp", {"SystemStructure.ssd": SSD, "resources/zeros.bin": bytes(ZEROS)})
    size = bomb.stat().st_size
    assert size < ZEROS / 500
    assert master_main([str(bomb), "--check"]) == 2
    err = capsys.readouterr().err.splitlines()
    with zipfile.ZipFile(bomb) as z:
        csize = z.getinfo("resources/zeros.bin").compress_size
    assert err == [
        f"error: {bomb}: resources/zeros.bin: expands {ZEROS / csize:.0f} times ({ZEROS} bytes from {csize}); "
        "expected at most 200 times for a member over 1 MiB (docs/reliability.md)"
    ]
    assert _written(extract_root) == [] and not list(extract_root.rglob("ssp_*"))


def test_an_fmu_bomb_is_refused_at_validation_before_its_model_description_is_read(tmp_path, capsys):
    fmu = _zip(tmp_path / "bomb.fmu", {"modelDescription.xml": b" " * ZEROS})
    doc = {
        "components": {"b": {"fmu": "bomb.fmu"}},
        "connections": [],
        "time": {"start": 0.0, "stop": 0.01, "step": 0.001},
    }
    scn = tmp_path / "s.json"
    scn.write_text(json.dumps(doc))
    assert master_main([str(scn), "--check"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"error: {scn}: components.b.fmu: {fmu}: modelDescription.xml: expands ")
    assert line.endswith("expected at most 200 times for a member over 1 MiB (docs/reliability.md)")


def test_too_many_members_and_too_much_in_all_are_refused(tmp_path, monkeypatch):
    many = _zip(tmp_path / "many.zip", {f"resources/{j}": b"" for j in range(archive.MAX_MEMBERS + 1)})
    assert archive.archive_problem(many) == ("", "10001 members; expected at most 10000 (docs/reliability.md)")
    big = _zip(tmp_path / "big.zip", {"a": bytes(range(256)) * 8, "b": bytes(range(256)) * 8})  # 4096 bytes
    monkeypatch.setattr(archive, "MAX_UNPACKED_BYTES", 4000)
    assert archive.archive_problem(big) == ("", "expands to 4096 bytes; expected at most 0 MiB (docs/reliability.md)")
    with pytest.raises(archive.ArchiveError):
        archive.extract(big, tmp_path / "out")
    assert not (tmp_path / "out").exists()  # nothing written
    monkeypatch.setattr(archive, "MAX_UNPACKED_BYTES", 4096)
    assert archive.archive_problem(big) is None
    monkeypatch.undo()
    # a member that compresses well but is small is no bomb
    assert archive.archive_problem(_zip(tmp_path / "spaces.zip", {"x.txt": b" " * 2**20})) is None


@pytest.mark.parametrize("name", ["../evil.txt", "/etc/evil", "C:/evil", "a/../../evil"])
def test_a_member_outside_the_folder_is_refused(tmp_path, name):
    z = _zip(tmp_path / "x.zip", {name: b"x"})
    assert archive.archive_problem(z) == (name, "archive member outside the archive's folder")


def test_an_archive_whose_data_lies_about_its_size_fails_without_writing_more(tmp_path):
    # a member declared 10 bytes that holds 1 MiB: zipfile stops at the declared size and fails the CRC
    path = _zip(tmp_path / "liar.zip", {"m": bytes(2**20)})
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("m")
    cd = data.rfind(b"PK\x01\x02")  # the central directory's entry: its uncompressed size at offset 24
    data[cd + 24 : cd + 28] = (10).to_bytes(4, "little")
    lh = info.header_offset  # and the local header's, at 22
    data[lh + 22 : lh + 26] = (10).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(archive.ArchiveError, match="cannot extract"):
        archive.extract(path, tmp_path / "out")
    assert (tmp_path / "out" / "m").stat().st_size <= 10


def test_only_what_a_run_needs_is_extracted(tmp_path, gain_fmu):
    fmu = tmp_path / "gain.fmu"
    shutil.copy(gain_fmu, fmu)
    with zipfile.ZipFile(fmu, "a") as z:
        z.writestr("documentation/manual.txt", "read me")
        z.writestr("sources/gain.c", "int x;")
        z.writestr("extra/junk.bin", bytes(100))
    folder = Path(slaves._extract_once(fmu))
    got = {str(p.relative_to(folder)).split("/")[0] for p in folder.rglob("*") if p.is_file()}
    assert got == {"modelDescription.xml", "resources", "binaries"}, got
    ssp_file = _zip(
        tmp_path / "s.ssp",
        {"SystemStructure.ssd": SSD, "resources/p.ssv": b"<x/>", "documentation/a.pdf": b"%PDF", "notes.txt": b"n"},
    )
    folder = ssp._extract(ssp_file)
    assert sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()) == [
        "SystemStructure.ssd",
        "resources/p.ssv",
    ]
