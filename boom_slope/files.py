"""Files that appear whole or not at all: written beside their destination under a hidden temporary
name, then renamed into place (atomic on one file system). The temporaries get the permissions the
user's umask gives a new file (tempfile's 0600 would hide a model file or a plot from the rest of the
team once renamed).
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def umask() -> int:
    """The process's umask (reading it means setting it: set it straight back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _folder(target: Path) -> Path:
    return target.parent if str(target.parent) else Path(".")


def staged_file(target: str | Path, suffix: str = "") -> Path:
    """A new empty file beside `target` (hidden, named after it), mode 0666 less the umask."""
    target = Path(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=_folder(target))
    os.close(fd)
    os.chmod(tmp, 0o666 & ~umask())
    return Path(tmp)


def staged_dir(target: str | Path) -> Path:
    """A new empty folder beside `target` (hidden, named after it), mode 0777 less the umask."""
    target = Path(target)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=_folder(target)))
    os.chmod(tmp, 0o777 & ~umask())
    return tmp


@contextmanager
def replacing(target: str | Path, suffix: str = "") -> Iterator[Path]:
    """Write to the path this yields; when the block ends without an error it replaces `target`,
    otherwise it is removed and `target` is as it was."""
    target = Path(target)
    tmp = staged_file(target, suffix)
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


__all__ = ["replacing", "staged_dir", "staged_file", "umask"]
