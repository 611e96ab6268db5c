"""C libraries built at run time by the machine's C compiler, cached, and checked bit for bit before use.

Shared by the compiled N–E kernel (:mod:`rnecli.dynamics.compiled`, C text generated per robot) and the
compiled per-sample stages around it (:mod:`rnecli.analysis.native`: the report accumulation; fixed C
text). Each is a :class:`Library`: its C text, a loader (the shared object → something callable) and a
self-check (the loaded thing against the numpy code it replaces, on a few inputs, every output bit).

**Bit for bit.** The build forbids what could change an IEEE-754 result: ``-ffp-contract=off`` (no fused
multiply-add, which rounds once instead of twice) and no ``-ffast-math`` (no reassociation, no flush of
subnormals to zero). + − × ÷, negation, comparisons and ``fabs`` are exact or correctly rounded, so the
same operations on the same operands in the same order give the same doubles in C as in numpy. A library
that fails its self-check is set aside for good (``<key>.bad``).

**When** (environment variable ``RNECLI_KERNEL``, for every library): ``auto`` (the default) uses a cached
library, and builds a missing one in the background once the process has done enough work for it to
pay; ``numpy`` never compiles; ``compiled`` builds on first use and waits. Without a C compiler (``$CC``,
else ``cc`` on the PATH), with ``RNECLI_NO_CACHE`` set, or when a build fails: numpy, with the same results.

**Cache.** ``$XDG_CACHE_HOME/rnecli/kernels/<key>.so`` (the model cache's folder,
:mod:`rnecli.loaders.cache`), ``<key>`` a SHA-256 of the C text, the compiler command and flags, the
machine architecture and the CPU's feature flags. Built in a temporary folder by a process of its own
(it finishes and fills the cache even when the run that started it ends first), copied in under a
temporary name and renamed: concurrent runs see a whole library or none; a lock file makes concurrent
runs wait for one build instead of each doing its own. A shared library runs code when it is loaded, like
Python's own ``__pycache__``: the folder is made private to the user (mode 0700).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any, Callable

# ctypes, subprocess, tempfile, hashlib … are imported where used: a small run imports this module and
# must not pay for them (~30 ms).

ENVIRONMENT = "RNECLI_KERNEL"
MODES = ("auto", "numpy", "compiled")
#: -O1: the register allocator is most of a build and its time grows faster than the code; -O2 took 3×
#: as long for a kernel no faster.
FLAGS = ("-O1", "-ffp-contract=off", "-fno-fast-math", "-fno-strict-aliasing", "-fPIC", "-shared")
NATIVE = "-march=native"  # dropped, and the build retried, by a compiler that refuses it
PROBE_EVERY = 0.25  # seconds between looks in the cache for a library another process is building
BUILD_TIMEOUT = 900.0  # seconds; a 32-joint tree's kernel builds in 5–10
ERROR_KEPT = 86400.0  # seconds a failed build is not retried in auto mode (a compiler may be installed since)


def mode() -> str:
    """``RNECLI_KERNEL``: auto (also when unset or unknown), numpy or compiled."""
    value = os.environ.get(ENVIRONMENT, "").strip().lower()
    return value if value in MODES else "auto"


def available() -> bool:
    """Whether libraries may be used at all: the cache they live in is on."""
    from .loaders.cache import enabled

    return enabled()


_CPU_FEATURES: str | None = None


def cpu_features() -> str:
    """The CPU's feature flags (Linux: the ``flags``/``Features`` line of /proc/cpuinfo), "" if unknown:
    then the build is for the architecture's baseline, without -march=native. Read once per process."""
    global _CPU_FEATURES
    if _CPU_FEATURES is None:
        _CPU_FEATURES = _read_cpu_features()
    return _CPU_FEATURES


def _read_cpu_features() -> str:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as info:
            for line in info:
                key, _, value = line.partition(":")
                if key.strip() in ("flags", "Features"):
                    return " ".join(sorted(set(value.split())))
    except OSError:
        pass
    return ""


_COMPILERS: dict[str, list | None] = {}


def compiler() -> list | None:
    """The C compiler's command (``$CC``, else ``cc``) if it is on the PATH, else None; looked up once
    per process and value of ``$CC`` (~5 ms each: every library asks)."""
    import shlex
    import shutil

    chosen = os.environ.get("CC", "") or "cc"
    if chosen not in _COMPILERS:
        argv = shlex.split(chosen)
        _COMPILERS[chosen] = argv if argv and shutil.which(argv[0]) else None
    found = _COMPILERS[chosen]
    return None if found is None else list(found)


def doubles_strides(array) -> list[int] | None:
    """``array``'s strides in doubles when C may read and write it in place (native float64, aligned,
    every stride a whole number of doubles), else None."""
    import numpy as np

    if not (array.dtype == np.float64 and array.dtype.isnative and array.ctypes.data % 8 == 0):
        return None
    if any(step % 8 for step in array.strides):
        return None
    return [step // 8 for step in array.strides]


def c_function(path: Path, name: str, signature: str):
    """The function ``name`` of the shared library at ``path``, returning nothing, its arguments by
    ``signature``: one letter each, ``i`` a 64-bit integer, ``p`` a pointer. Raises OSError when the
    library cannot be loaded, AttributeError when it has no such function (:meth:`Library.probe` then
    removes it)."""
    import ctypes

    function = getattr(ctypes.CDLL(str(path)), name)
    function.restype = None
    function.argtypes = [{"i": ctypes.c_longlong, "p": ctypes.c_void_p}[letter] for letter in signature]
    return function


class Library:
    """One C library in this process: loaded, being built, set aside, or not looked for yet.

    ``text``: the C source. ``what``: its name in messages ("compiled kernel"). ``load``: the built
    shared object's path → the loaded form (raises OSError when it cannot be loaded). ``check``: the
    loaded form → whether it gives the numpy code's results bit for bit. ``version``: bumped by the owner
    when its calling convention changes (older libraries then match no key); any value with a stable
    ``repr`` (a fixed library's owner adds numpy's version: its self-check compares with numpy, so a
    verdict, ``.bad`` included, holds for one numpy only).
    """

    def __init__(self, text: str, *, what: str, load: Callable[[Path], Any], check: Callable[[Any], bool],
                 version: object = 1):
        import hashlib
        import platform

        from .loaders.cache import cache_folder

        self.text, self.what, self._load, self._check = text, what, load, check
        self.lock = threading.Lock()
        cpu = cpu_features()
        self.compiler = compiler()
        self.flags = (*FLAGS, NATIVE) if cpu else FLAGS
        digest = hashlib.sha256(repr((version, self.compiler, self.flags, platform.machine(), cpu)).encode())
        digest.update(text.encode())
        self.path = cache_folder() / "kernels" / f"{digest.hexdigest()}.so"
        self.loaded: Any = None
        self.failed: str | None = None  # why there is no compiled form in this process
        self.builder: threading.Thread | None = None
        self.process: Any = None  # this process's build (a subprocess.Popen), if it started one
        self.scratch: str | None = None
        self.work = 0.0  # the owner's measure of the work done without the library (see :meth:`consider`)
        self.probed = -1e300
        with _libraries_lock:
            _libraries.append(self)

    def probe(self) -> Any:
        """The cached library, loaded and checked, if there is one (looked for at most every PROBE_EVERY s)."""
        now = time.monotonic()
        if now - self.probed < PROBE_EVERY:
            return None
        self.probed = now
        bad = self.path.with_suffix(".bad")
        if bad.exists():
            self.failed = f"its {self.what} failed the bit-identity check"
            return None
        if not self.path.exists():
            return None
        try:
            loaded = self._load(self.path)
        except (OSError, AttributeError):  # truncated, or foreign (no such function): rebuilt by whoever needs it next
            try:
                self.path.unlink()
            except OSError:
                pass
            return None
        if not self._check(loaded):
            self.failed = f"its {self.what} failed the bit-identity check"
            try:
                bad.touch()
            except OSError:
                pass
            return None
        self.loaded = loaded
        return loaded

    def consider(self, work: float, compile_work: float, chosen: str) -> None:
        """Count ``work`` done towards building this library: in compiled mode build it now (and wait), in
        auto mode start a background build once the total reaches ``compile_work``. Looks in the cache
        first. Call with :attr:`lock` held."""
        self.work += work
        idle = self.builder is None or not self.builder.is_alive()
        if self.loaded is None and self.failed is None and idle and self.probe() is None and self.failed is None:
            if chosen == "compiled":
                self.build(wait=True)
                self.probe()
            elif self.work >= compile_work and self.builder is None:
                self.build(wait=False)

    def build(self, wait: bool) -> None:
        """Start building the library into the cache, in a process of its own, unless another process is
        building it; ``wait`` for it. A failure leaves ``failed`` set, and ``<key>.error`` in the cache
        with the compiler's words."""
        import json
        import subprocess
        import sys
        import tempfile

        if self.compiler is None:
            self.failed = "no C compiler ($CC, or cc on the PATH)"
            return
        folder = self.path.parent
        lock, error = self.path.with_suffix(".lock"), self.path.with_suffix(".error")
        try:
            folder.mkdir(parents=True, exist_ok=True, mode=0o700)
            if not wait and error.exists() and time.time() - error.stat().st_mtime < ERROR_KEPT:
                self.failed = f"it failed to build recently (see {error})"
                return
            try:
                held = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
            except FileExistsError:  # another process builds it, or died building it
                if not stale(lock):
                    if wait:
                        self._wait_for_other(lock)
                    return
                held = os.open(lock, os.O_WRONLY | os.O_TRUNC)  # this process takes the build over
            try:
                scratch = tempfile.mkdtemp(prefix="rnecli-kernel-")
                source = Path(scratch) / "kernel.c"
                source.write_text(self.text)
                job = {"argv": [*self.compiler, *self.flags], "native": NATIVE, "source": str(source),
                       "library": str(Path(scratch) / "kernel.so"), "target": str(self.path),
                       "partial": str(folder / f".{self.path.name}.{os.getpid()}.partial"),
                       "error": str(error), "lock": str(lock), "scratch": scratch, "timeout": BUILD_TIMEOUT}
                process = subprocess.Popen([sys.executable, "-c", _BUILDER, json.dumps(job)],
                                           stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL, start_new_session=True)
                os.write(held, str(process.pid).encode())  # whose build it is: see stale()
            finally:
                os.close(held)
            self.process, self.scratch = process, scratch
        except OSError as failure:
            self.failed = f"cannot build it: {failure}"
            return
        if wait:
            process.wait()
            self._after_build()
        else:
            def finish() -> None:
                process.wait()
                self._after_build()
            self.builder = threading.Thread(target=finish, name=f"rnecli {self.what} build", daemon=True)
            self.builder.start()

    def _wait_for_other(self, lock: Path) -> None:
        deadline = time.monotonic() + BUILD_TIMEOUT
        while lock.exists() and not stale(lock) and time.monotonic() < deadline:
            time.sleep(0.05)
        self._after_build()

    def cancel(self) -> None:
        """Stop this process's build, if running (the run was interrupted): the compiler's whole
        process group, then its lock and scratch folder (a killed builder cleans nothing up)."""
        import shutil
        import signal

        process = self.process
        if process is None or process.poll() is not None:
            return
        try:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=5)
        except (OSError, ValueError, TimeoutError):
            pass
        lock = self.path.with_suffix(".lock")
        try:
            if lock.read_text().strip() == str(process.pid):
                lock.unlink()
        except OSError:
            pass
        if self.scratch:
            shutil.rmtree(self.scratch, ignore_errors=True)

    def _after_build(self) -> None:
        error = self.path.with_suffix(".error")
        if not self.path.exists() and error.exists():
            lines = error.read_text(errors="replace").strip().splitlines()
            self.failed = f"the C compiler failed: {lines[-1] if lines else '?'}"
        self.probed = -1e300

    def status(self) -> str:
        """One line on this library in this process (for ``--verbose`` and tests)."""
        if self.loaded is not None:
            return f"{self.what} {self.path}"
        if self.failed is not None:
            return f"numpy: {self.failed}"
        if self.builder is not None and self.builder.is_alive():
            return f"numpy while the {self.what} builds"
        return "numpy"


# The build, run as ``python -c`` in its own session: the compiler's output is copied into the cache
# under a temporary name and renamed, or its complaint written to <key>.error; the lock goes last.
_BUILDER = """
import json, os, shutil, subprocess, sys
job = json.loads(sys.argv[1])
os.nice(5)  # behind the run that started it
def note(text):
    with open(job["error"] + ".partial", "w") as out:
        out.write(text)
    os.replace(job["error"] + ".partial", job["error"])
def build(argv):
    return subprocess.run(argv + ["-o", job["library"], job["source"]], stdin=subprocess.DEVNULL,
                          capture_output=True, timeout=job["timeout"])
try:
    done = build(job["argv"])
    if done.returncode != 0 and job["native"] in job["argv"]:  # a compiler without -march=native
        done = build([a for a in job["argv"] if a != job["native"]])
    if done.returncode == 0:
        shutil.copyfile(job["library"], job["partial"])
        os.replace(job["partial"], job["target"])
    else:
        note(done.stderr.decode(errors="replace")[-4000:] or f"exit status {done.returncode}")
except Exception as failure:
    note(f"{type(failure).__name__}: {failure}")
finally:
    shutil.rmtree(job["scratch"], ignore_errors=True)
    try:
        os.unlink(job["lock"])
    except OSError:
        pass
"""


def stale(lock: Path) -> bool:
    """Whether a build lock is left over: its builder (the pid it holds) is gone, it holds no pid
    after a few seconds (its maker died between creating and writing it), or it is older than any
    build takes."""
    try:
        text = lock.read_text().strip()
        age = time.time() - lock.stat().st_mtime
    except OSError:
        return False  # gone meanwhile: the build ended
    if age > BUILD_TIMEOUT:
        return True
    if not text.isdigit():
        return age > 10.0
    try:
        os.kill(int(text), 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, another user's
        pass
    return False


_libraries: list[Library] = []
_libraries_lock = threading.Lock()


def cancel_builds() -> None:
    """Stop the builds this process started (on Ctrl-C or SIGTERM: an interrupted run leaves no
    compiler running behind it; a run that ends normally lets its build finish and fill the cache)."""
    with _libraries_lock:
        libraries = list(_libraries)
    for library in libraries:
        library.cancel()


#: A fixed library's defaults (auto mode): calls of fewer rows stay in numpy (loading and checking a
#: library costs a few milliseconds, a small run's whole stage), and a process builds it after this many
#: rows done in numpy (~0.1 s of numpy work on a 7-DOF arm: a small run never invokes the compiler).
MIN_ROWS = 8192
COMPILE_ROWS = 100_000


class FixedLibrary:
    """A library of fixed C text (the same on every machine, unlike a robot's kernel) behind a hot path of
    numpy code: :meth:`for_rows` hands out its loaded form for a call of ``rows`` rows, or None (numpy).

    Auto mode: calls of fewer than ``min_rows`` rows (:data:`MIN_ROWS`) stay in numpy; the library is
    built in the background once the process has done ``compile_rows`` (:data:`COMPILE_ROWS`) rows in
    numpy. ``text``, ``what``, ``load``, ``check``, ``version``: as for :class:`Library`, made on first
    need; numpy's version is added to ``version`` (the checks compare with numpy).
    """

    def __init__(self, text: str, *, what: str, load: Callable[[Path], Any], check: Callable[[Any], bool],
                 version: object, min_rows: int = MIN_ROWS, compile_rows: int = COMPILE_ROWS):
        self.what, self.load, self.check, self.version = what, load, check, version
        self.text, self.min_rows, self.compile_rows = text, min_rows, compile_rows
        self.library: Library | None = None
        self._unavailable = False
        self._lock = threading.Lock()

    def for_rows(self, rows: int) -> Any:
        chosen = mode()
        if chosen == "numpy" or rows == 0 or (chosen == "auto" and rows < self.min_rows):
            return None
        library = self.library
        if library is not None and library.loaded is not None:
            return library.loaded
        if not available():
            return None
        if library is None:
            with self._lock:
                if self.library is None and not self._unavailable:
                    try:
                        import numpy

                        self.library = Library(self.text, what=self.what, load=self.load, check=self.check,
                                               version=(self.version, numpy.__version__))
                    except (OSError, RuntimeError, KeyError):  # no home folder for the cache: numpy only
                        self._unavailable = True
                library = self.library
        if library is None or library.failed is not None:
            return None
        with library.lock:
            library.consider(rows, self.compile_rows, chosen)
            return library.loaded

    def status(self) -> str:
        """One line on the library in this process (for tests)."""
        return "numpy (not looked for in this process)" if self.library is None else self.library.status()

    def forget(self) -> None:
        """Forget the library (for tests: a changed ``$CC`` or cache folder)."""
        with self._lock:
            if self.library is not None:
                forget(self.library)
            self.library, self._unavailable = None, False


def forget(library: Library) -> None:
    """Drop ``library`` from the builds :func:`cancel_builds` looks at (its owner forgot it)."""
    with _libraries_lock:
        if library in _libraries:
            _libraries.remove(library)
