"""Limits on the zip archives the master opens (FMUs, SSP archives), checked before a byte is extracted.

A zip's central directory declares every member's name and sizes; :func:`archive_problem` checks them all
against the limits below before anything is written, and :func:`extract` then writes only the members a
caller needs, streamed, so that what is written can never exceed what was checked (Python's ``zipfile``
stops a member at its declared size and fails its CRC check if the data says otherwise). The limits, why
they have these values and the messages: docs/reliability.md.
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path, PurePosixPath
from typing import Callable

#: Members of an archive: our FMUs have about 30, a vendor FMU a few hundred.
MAX_MEMBERS = 10_000
#: Total size of the members once extracted [bytes]: ours are a few MB, a vendor FMU can be hundreds.
MAX_UNPACKED_BYTES = 2**30
#: Compression ratio of one member (its size over its compressed size), for members larger than
#: :data:`RATIO_FLOOR`: deflate reaches about 1030 on zeros, source, XML and binaries 3-20.
MAX_RATIO = 200
#: Members up to this size [bytes] may compress as well as they like (a file of spaces, an empty table).
RATIO_FLOOR = 2**20

_CHUNK = 1 << 20


def _outside(name: str) -> bool:
    parts = PurePosixPath(name).parts
    return name.startswith(("/", "\\")) or ".." in parts or (bool(parts) and ":" in parts[0]) or "\0" in name


def archive_problem(path: str | Path) -> tuple[str, str] | None:
    """``(member, what)`` for the first reason not to extract the zip at ``path`` (``member`` is "" for the
    archive as a whole), or None. Reads the central directory only."""
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except zipfile.BadZipFile as exc:
        return "", f"not a zip archive ({exc})"
    except (OSError, ValueError, EOFError) as exc:  # ValueError: a corrupt directory; EOFError: a cut one
        return "", f"cannot read the archive: {exc}"
    if len(infos) > MAX_MEMBERS:
        return "", f"{len(infos)} members; expected at most {MAX_MEMBERS} (docs/reliability.md)"
    total = 0
    for info in infos:
        if _outside(info.filename):
            return info.filename, "archive member outside the archive's folder"
        total += info.file_size
        if info.file_size > RATIO_FLOOR and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            ratio = info.file_size / max(info.compress_size, 1)
            return info.filename, (
                f"expands {ratio:.0f} times ({info.file_size} bytes from {info.compress_size}); expected at most "
                f"{MAX_RATIO} times for a member over {RATIO_FLOOR // 2**20} MiB (docs/reliability.md)"
            )
    if total > MAX_UNPACKED_BYTES:
        return "", (
            f"expands to {total} bytes; expected at most {MAX_UNPACKED_BYTES // 2**20} MiB (docs/reliability.md)"
        )
    return None


class ArchiveError(ValueError):
    """An archive refused by :func:`archive_problem`, or that failed while it was extracted."""

    def __init__(self, path: str | Path, member: str, what: str):
        self.path, self.member, self.what = str(path), member, what
        super().__init__(f"{path}: {member}: {what}" if member else f"{path}: {what}")


def extract(path: str | Path, folder: str | Path, wanted: Callable[[str], bool] | None = None) -> list[str]:
    """Extract the members of the zip at ``path`` for which ``wanted(name)`` is true (all by default) into
    ``folder``, after :func:`archive_problem` found nothing; return their names.

    Raises
    ------
    ArchiveError
        Refused by the limits (nothing written), or a member that fails while it is read (a bad CRC: what
        was written of it stays in ``folder``, which the caller removes).
    """
    problem = archive_problem(path)
    if problem:
        raise ArchiveError(path, *problem)
    folder = Path(folder)
    names = []
    try:
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                if wanted is not None and not wanted(info.filename):
                    continue
                target = folder.joinpath(*PurePosixPath(info.filename).parts)
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with z.open(info) as src, open(target, "wb") as dst:  # stops at the declared size
                    shutil.copyfileobj(src, dst, _CHUNK)
                names.append(info.filename)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError) as exc:
        raise ArchiveError(path, "", f"cannot extract: {exc}") from None
    return names


def fmu_member(name: str) -> bool:
    """Whether an FMU's member is needed to run it: its model description, its resources, its binaries (all
    platforms': a member's name says little about what loads it). Its documentation, sources and anything else
    stay in the archive."""
    return name == "modelDescription.xml" or name.startswith(("resources/", "binaries/"))
