"""Output files that appear whole or not at all: write to a temporary name in the same folder, then rename.

The one implementation of that rule in rnecli. The temporary file is made beside the target (the
same file system, so the final rename is atomic), named ``.<target name>.<pid>-<random>.partial``
(recognisable: the batch runner and the next run on the same output remove those whose process is
gone). A temporary is renamed over its target only after every write, the flush and the close have
succeeded (and ``fsync`` where the output is promised durable, e.g. batch results that
``--skip-existing`` trusts); on any failure it is removed and the target is left as it was. It gets
the permissions a newly created file would have (``0o666`` less the umask; ``mkstemp`` makes it
``0o600``). Ways in:

* :class:`AtomicOutput` — a binary file handle (or standard output for ``-``), for writers that write bytes;
* :class:`AtomicPath` — a temporary *name*, for a library that opens the file itself (rerun's ``FileSink``);
* :class:`OutputTransaction` — every output of one run (result, sidecar, report, fit, recording)
  committed together at its end, or none: while one is active (``with OutputTransaction():``), a
  finished :class:`AtomicOutput` / :class:`AtomicPath` is not renamed at once but handed to it.
  Transactions nest: an inner one commits into the outer one (``independent=True``: on its own, as a
  batch file's outputs are, so that a finished file stays finished).

Operating-system errors met while writing (a full disk, a read-only file system, a file-size limit, a
closed standard output) are raised as :class:`rnecli.errors.OutputError`, one line naming the file.
"""

from __future__ import annotations

import contextvars
import errno
import os
import re
import sys
from pathlib import Path
from typing import IO, Any

from ..errors import InputError, OutputError, output_error

_active: contextvars.ContextVar[OutputTransaction | None] = contextvars.ContextVar("rnecli_output_transaction",
                                                                                   default=None)


class OutputTransaction:
    """The outputs of one run, committed together (in the order they finished) or discarded together.

    ``with OutputTransaction():`` commits on a clean exit (and on an exception of a type in
    ``commit_on``, e.g. click's ``Exit`` carrying a status the run decided on) and discards otherwise.
    ``durable``: every output is ``fsync``-ed before it is renamed (and the folder after).
    """

    def __init__(self, *, independent: bool = False, durable: bool = False, commit_on: tuple = ()) -> None:
        self.independent = independent
        self.durable = durable
        self.commit_on = tuple(commit_on)
        self._entries: list[tuple[Path, Path]] = []  # (temporary, target)
        # Every temporary made while this transaction was active and not yet handed back: one that
        # a writer abandoned half-opened (a signal between mkstemp and its with block) goes too.
        self._made: set[Path] = set()
        self._parent: OutputTransaction | None = None
        self._token: contextvars.Token | None = None

    def add(self, temporary: Path, target: Path) -> None:
        """A finished temporary file (written, flushed, closed) to be renamed to ``target`` at commit."""
        self._entries.append((Path(temporary), Path(target)))

    def made(self, temporary: Path) -> None:
        """A temporary file is about to be created (it is removed with the transaction unless it is added)."""
        self._made.add(Path(temporary))

    def unmade(self, temporary: Path) -> None:
        """The temporary announced by :meth:`made` was not created (its name was taken, or the folder
        refused it): nothing of ours to remove."""
        self._made.discard(Path(temporary))

    def commit(self) -> None:
        """Rename every temporary over its target (into the outer transaction when nested)."""
        entries, self._entries = self._entries, []
        made, self._made = self._made - {temporary for temporary, _ in entries}, set()
        if self._parent is not None and not self.independent:
            self._parent._entries.extend(entries)
            self._parent._made |= made  # still open (a recording spanning the run): the outer one's now
            return
        for temporary in made:
            _unlink(temporary)  # abandoned: made but never finished
        for k, (temporary, target) in enumerate(entries):
            try:
                _move_into_place(temporary, target)
            except OSError as error:
                for rest, _ in entries[k:]:
                    _unlink(rest)
                raise output_error(target, error) from None
        if self.durable:
            for directory in {target.parent for _, target in entries}:
                _fsync_directory(directory)

    def discard(self) -> None:
        """Remove every temporary; no target is touched."""
        entries, self._entries = self._entries, []
        made, self._made = self._made, set()
        for temporary in {temporary for temporary, _ in entries} | made:
            _unlink(temporary)

    def __enter__(self) -> OutputTransaction:
        self._parent = _active.get()
        if self._parent is not None and self._parent.durable:
            self.durable = True  # what the outer transaction promises holds for what joins it
        self._token = _active.set(self)
        return self

    def __exit__(self, exc_type, exc, tb):
        assert self._token is not None, "OutputTransaction: __exit__ without __enter__"
        _active.reset(self._token)
        self._token = None
        if exc_type is None or (self.commit_on and issubclass(exc_type, self.commit_on)):
            self.commit()
        else:
            self.discard()
        return False


def active_transaction() -> OutputTransaction | None:
    """The transaction the outputs being written now join, if any."""
    return _active.get()


#: The largest piece handed to one ``write`` call. Why: for a large write, Linux (6.x, ext4 and
#: others with large folios) puts the data in large page-cache folios, which need contiguous
#: free memory; on a virtual machine whose memory is backed on first touch that memory is often
#: fresh, and writing 540 MiB in 4–9 MiB calls took 0.3–8 s of system time here, erratically,
#: against a median of 0.14–0.28 s in calls of 64–256 KiB (``bench/write_sizes.py``; a cold host
#: still makes the odd run slow at any size). A CSV chunk's text is ~9 MiB: a 1e6-sample CSV run's
#: system time went from 5.5–8.1 s to 1.2–1.7 s.
_WRITE_PIECE = 1 << 18


class _GuardedFile:
    """A binary file whose ``OSError``s (``BrokenPipeError`` aside: a reader that stopped is not a
    failure to write) become :class:`OutputError` naming the output."""

    def __init__(self, raw, name: str) -> None:
        self._raw = raw
        self._name = name

    def write(self, data) -> int:
        try:
            view = memoryview(data) if isinstance(data, (bytes, bytearray, memoryview)) else None
            if view is None or view.nbytes <= _WRITE_PIECE or not view.c_contiguous:
                return self._raw.write(data)  # (anything else as the file takes it, errors included)
            if view.ndim != 1 or view.itemsize != 1:
                view = view.cast("B")
            for start in range(0, view.nbytes, _WRITE_PIECE):
                self._raw.write(view[start:start + _WRITE_PIECE])
            return view.nbytes
        except BrokenPipeError:
            raise
        except (OSError, ValueError) as error:  # ValueError: written after the file was closed
            raise _as_output_error(self._name, error) from None

    def flush(self) -> None:
        try:
            self._raw.flush()
        except BrokenPipeError:
            raise
        except OSError as error:
            raise output_error(self._name, error) from None

    def close(self) -> None:
        try:
            self._raw.close()
        except BrokenPipeError:
            raise
        except OSError as error:
            raise output_error(self._name, error) from None

    def __getattr__(self, name):  # tell, fileno, closed, ... as the file has them
        return getattr(self._raw, name)


class AtomicOutput:
    """``with AtomicOutput(path) as handle:`` — a binary file handle on a temporary file beside
    ``path``; on a clean exit it is flushed, closed (fsync-ed when ``durable``) and renamed to
    ``path`` (or handed to the active :class:`OutputTransaction`); on an exception, or when any of
    that fails, it is removed and ``path`` is untouched.

    ``path == "-"`` writes to standard output instead (nothing to rename). ``independent``: rename
    at once even within a transaction (e.g. batch's ``report.json``, written also on the way out of
    an interrupted batch).
    """

    def __init__(self, path, *, durable: bool | None = None, independent: bool = False) -> None:
        self.path = path
        self.temporary: Path | None = None
        self.handle: IO[bytes] | None = None
        self.durable = durable
        self.independent = independent

    def __enter__(self) -> IO[bytes]:
        if str(self.path) == "-":
            stdout = sys.stdout
            if stdout is None or getattr(stdout, "buffer", None) is None:  # `-o - >&-`
                raise OutputError("-", "standard output is closed")
            self.handle = _GuardedFile(stdout.buffer, "-")  # type: ignore[assignment]
            return self.handle  # type: ignore[return-value]
        fd, self.temporary = _temporary_beside(Path(self.path))
        self.handle = _GuardedFile(os.fdopen(fd, "wb"), str(self.path))  # type: ignore[assignment]
        return self.handle  # type: ignore[return-value]

    def __exit__(self, exc_type, exc, tb):
        assert self.handle is not None, "AtomicOutput: __exit__ without __enter__"
        if self.temporary is None:
            if exc_type is None:
                self.handle.flush()
            return False
        transaction = None if self.independent else _active.get()
        if exc_type is not None:
            try:
                self.handle.close()
            except (OSError, OutputError):
                pass  # the run already failed; the temporary goes either way
            _unlink(self.temporary)
            return False
        try:
            # Why each step before the rename: a failed flush or close (disk full, quota, file-size
            # limit) means the temporary is short; renaming it would replace a good output with it.
            self.handle.flush()
            durable = self.durable if self.durable is not None else (transaction is not None and transaction.durable)
            if durable:
                try:
                    os.fsync(self.handle.fileno())
                except OSError as error:
                    raise output_error(self.path, error) from None
            self.handle.close()
        except BaseException:
            try:
                self.handle.close()
            except (OSError, OutputError):
                pass
            _unlink(self.temporary)
            raise
        if transaction is not None:
            transaction.add(self.temporary, Path(self.path))
            return False
        try:
            _move_into_place(self.temporary, self.path)
        except OSError as error:
            _unlink(self.temporary)
            raise output_error(self.path, error) from None
        return False


class AtomicPath:
    """A temporary file beside ``target`` (created empty at once) whose *name*, ``self.path``, is
    handed to a library that writes by name. ``commit()`` moves it into place at ``target`` (or hands
    it to the active :class:`OutputTransaction`); ``discard()`` removes it; whichever comes first
    wins, later calls do nothing. The library must have closed the file before ``commit()``.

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
        if self._settled:
            return
        self._settled = True
        transaction = _active.get()
        if transaction is not None:
            transaction.add(self.path, self.target)
            return
        try:
            _move_into_place(self.path, self.target)
        except OSError as error:
            _unlink(self.path)
            raise output_error(self.target, error) from None

    def discard(self) -> None:
        """Remove the temporary file; nothing is left at ``target``."""
        if not self._settled:
            self._settled = True
            _unlink(self.path)

    def __enter__(self) -> AtomicPath:
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


def check_writable(target) -> None:
    """Refuse now, before any work, an output whose folder cannot take it: the folder is missing,
    is not a folder, is read-only or not writable (tried for real: a probe temporary file is made
    and removed, since permission bits say nothing about a read-only mount or for root), or
    ``target`` itself is a folder. Also removes stale temporaries of ``target``
    (:func:`remove_stale_temporaries`). ``-`` (standard output) is checked to be open."""
    if str(target) == "-":
        if sys.stdout is None or getattr(sys.stdout, "buffer", None) is None:
            raise OutputError("-", "standard output is closed")
        return
    target = Path(str(target))
    if target.is_dir():
        raise InputError(str(target), None, "cannot write: is a folder (expected a file name)")
    fd, probe = _temporary_beside(target)
    try:
        os.close(fd)
    finally:
        _unlink(probe)
    remove_stale_temporaries(target)


def remove_stale_temporaries(target) -> list[Path]:
    """Remove the temporaries of ``target`` left by a killed run (SIGKILL, power loss): those whose
    writer process no longer exists (a live one may be a concurrent run's). Returns what was removed."""
    target = Path(str(target))
    directory = target.parent if str(target.parent) else Path(".")
    prefix = f".{target.name}."
    removed: list[Path] = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        if not (name.startswith(prefix) and name.endswith(".partial")):
            continue
        match = _PID.match(name[len(prefix):])
        if match is not None and _alive(int(match.group(1))):
            continue
        path = directory / name
        if _unlink(path):
            removed.append(path)
    return removed


_PID = re.compile(r"(\d+)-")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def _temporary_beside(target: Path) -> tuple[int, Path]:
    """A new, empty temporary file in ``target``'s folder: (open descriptor, its path)."""
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        # A folder that is not there is a mistyped command line (bad input, status 3, as a missing
        # input file is); one that is there but refuses the file is the OS's (OutputError, status 7).
        what = "is not a folder" if directory.exists() else "does not exist"
        raise InputError(str(target), None, f"cannot write: folder '{directory}' {what}")
    # The name is registered with the active transaction *before* the file is made: a signal (SIGTERM
    # from a CI timeout) landing between the file's creation and its registration left a temporary
    # behind, now and then, where the interrupted run said none was kept. Registered first, a file
    # that was never made is simply not there to remove.
    transaction = _active.get()
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
    for _ in range(100):
        path = directory / f".{target.name}.{os.getpid()}-{os.urandom(5).hex()}.partial"  # as mkstemp: random
        if transaction is not None:
            transaction.made(path)
        try:
            fd = os.open(path, flags, 0o600)
        except FileExistsError:  # another's: not ours to remove
            if transaction is not None:
                transaction.unmade(path)
            continue
        except OSError as error:
            if transaction is not None:
                transaction.unmade(path)
            raise OutputError(target, f"{_reason(error)} in folder '{directory}'") from None
        return fd, path
    raise OutputError(target, f"cannot make a temporary file in folder '{directory}' (100 names taken)")


def _reason(error: OSError) -> str:
    from ..errors import os_reason

    return os_reason(error)


def _as_output_error(name: str, error: Exception) -> OutputError:
    if isinstance(error, OSError):
        return output_error(name, error)
    return OutputError(name, f"the file was closed ({error})")


def _move_into_place(temporary: Path, target) -> None:
    # mkstemp made the file 0o600; the output should have the permissions any new file would get.
    os.chmod(temporary, 0o666 & ~_umask())
    if _exchange(temporary, target):
        _unlink(temporary)  # now the old output (a leftover would be a stale .partial, removed later)
        return
    os.replace(temporary, target)


#: renameat2's flag that swaps two names atomically (Linux ≥ 3.15; ext4, xfs, btrfs, tmpfs …).
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2: Any = None  # libc's renameat2, looked up on first use (False: not available)


def _exchange(temporary: Path, target) -> bool:
    """Swap ``temporary`` with an existing regular file ``target`` in one atomic step; False when
    the target is no regular file or the system cannot (then ``os.replace`` does it).

    Why not ``os.replace`` always: ext4 (``auto_da_alloc``, its default) starts writing back the
    whole new file when a rename replaces an existing one, inside the rename: 0.4–0.8 s for a
    600 MB result, the largest single step after the computation. An exchange is not such a
    replace (the old file is unlinked afterwards), so it returns at once and the data are written
    back in the background as for any new file. Atomicity is the same (the target name holds the
    old or the new file, never neither); durability is what it is for any unsynced file, and a
    result promised durable is fsync-ed before this (``OutputTransaction(durable=True)``)."""
    global _renameat2
    import stat
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        if not stat.S_ISREG(os.lstat(target).st_mode):
            return False
    except OSError:
        return False  # no target: a plain rename, which costs nothing
    if _renameat2 is None:
        import ctypes

        try:
            function = ctypes.CDLL(None, use_errno=True).renameat2
            function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            _renameat2 = function
        except (AttributeError, OSError):
            _renameat2 = False  # an older libc
    if not _renameat2:
        return False
    return _renameat2(_AT_FDCWD, os.fsencode(temporary), _AT_FDCWD, os.fsencode(target), _RENAME_EXCHANGE) == 0


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory if str(directory) else ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as error:
        if error.errno not in (errno.EINVAL, errno.EBADF):  # not every file system can fsync a folder
            raise
    finally:
        os.close(fd)


def _unlink(path: Path) -> bool:
    try:
        os.unlink(path)
        return True
    except OSError:
        return False


def _umask() -> int:
    mask = os.umask(0)  # the only way to read the umask is to set it: put it straight back
    os.umask(mask)
    return mask
