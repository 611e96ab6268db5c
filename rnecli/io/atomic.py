"""Output files that appear whole or not at all: write to a temporary name in the same folder, then rename.

The one implementation of that rule in rnecli. The temporary file is made beside the target (the
same file system, so the final rename is atomic), named ``.<target name>.<random>.partial`` (what
the batch runner cleans up after a killed worker). On success it gets the permissions a newly
created file would have (``0o666`` less the umask; ``mkstemp`` makes it ``0o600``) and is renamed
over the target; on failure it is removed. Two ways in:

* :class:`AtomicOutput` — a binary file handle (or standard output for ``-``), for writers that write bytes;
* :class:`AtomicPath` — a temporary *name*, for a library that opens the file itself (rerun's ``FileSink``).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import IO

from ..errors import InputError


class AtomicOutput:
    """``with AtomicOutput(path) as handle:`` — a binary file handle on a temporary file beside
    ``path``; on a clean exit it is renamed to ``path``, on an exception it is removed.

    ``path == "-"`` writes to standard output instead (nothing to rename).
    """

    def __init__(self, path) -> None:
        self.path = path
        self.temporary: Path | None = None
        self.handle: IO[bytes] | None = None

    def __enter__(self) -> IO[bytes]:
        if str(self.path) == "-":
            import sys
            self.handle = sys.stdout.buffer
            return self.handle
        fd, self.temporary = _temporary_beside(Path(self.path))
        self.handle = os.fdopen(fd, "wb")
        return self.handle

    def __exit__(self, exc_type, exc, tb):
        assert self.handle is not None, "AtomicOutput: __exit__ without __enter__"
        if self.temporary is None:
            self.handle.flush()
            return False
        try:
            self.handle.close()
        finally:
            if exc_type is None:
                _move_into_place(self.temporary, self.path)
            else:
                self.temporary.unlink(missing_ok=True)
        return False


class AtomicPath:
    """A temporary file beside ``target`` (created empty at once) whose *name*, ``self.path``, is
    handed to a library that writes by name. ``commit()`` moves it into place at ``target``;
    ``discard()`` removes it; whichever comes first wins, later calls do nothing.

    Its lifetime may span several calls (the Rerun recorder opens it when made and commits it when
    the run finishes); as a context manager it commits on a clean exit and discards on an exception::

        with AtomicPath("out.rrd") as temporary:
            library.save(str(temporary.path))
    """

    def __init__(self, target) -> None:
        self.target = Path(str(target))
        fd, self.path = _temporary_beside(self.target)
        os.close(fd)
        self._settled = False

    def commit(self) -> None:
        """Rename the temporary file over ``target`` (with the permissions of a new file)."""
        if not self._settled:
            self._settled = True
            _move_into_place(self.path, self.target)

    def discard(self) -> None:
        """Remove the temporary file; nothing is left at ``target``."""
        if not self._settled:
            self._settled = True
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> AtomicPath:
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


def _temporary_beside(target: Path) -> tuple[int, Path]:
    """A new, empty temporary file in ``target``'s folder: (open descriptor, its path)."""
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise InputError(str(target), None, f"cannot write: folder '{directory}' does not exist")
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".partial", dir=directory)
    return fd, Path(name)


def _move_into_place(temporary: Path, target) -> None:
    # mkstemp made the file 0o600; the output should have the permissions any new file would get.
    os.chmod(temporary, 0o666 & ~_umask())
    os.replace(temporary, target)


def _umask() -> int:
    mask = os.umask(0)  # the only way to read the umask is to set it: put it straight back
    os.umask(mask)
    return mask
