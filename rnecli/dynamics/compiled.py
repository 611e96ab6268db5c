"""The N–E kernel as machine code: the traced program written out as C, built by the machine's C compiler.

**Why.** The numpy kernel (:mod:`rnecli.tracer`) makes one ufunc call per operation of the traced
recursion, on (N,) rows of a block of samples. Between two calls every intermediate goes to memory
and back (a row of 4096 samples is 32 KiB), and each call costs about a microsecond of dispatch: on a
32-joint robot that is most of the kernel's time (docs/method.md, "The compiled kernel"). The same
operations written as C, :data:`LANES_AVX2` samples at a time in one SIMD vector (GCC/Clang vector
extensions), keep every intermediate in a register or on the stack.

**Bit for bit the numpy kernel.** Every line of the numpy kernel becomes the same IEEE-754 operation
on the same operands in the same order (the build's flags: :mod:`rnecli.native`). The one function that
is not correctly rounded, ``tan`` (the joints' ``sincos``, one tan(q/2)), is not computed in C: numpy
computes it on the block first, exactly as the numpy kernel does, and the C code reads it as an input.
Before a library is used, a process runs it once against the numpy kernel on :data:`CHECK_SAMPLES`
samples and compares every output bit.

**When** (environment variable ``RNECLI_KERNEL``):

* ``auto`` (the default): a call with enough work (:data:`MIN_WORK`) uses the compiled kernel if one
  is in the cache, and once one is loaded every later call of the process uses it. If none is, and
  this process has worked the numpy kernel for :data:`COMPILE_WORK` sample-lines (a tenth of a
  second or so: long runs only), it is built in a background process while the numpy kernel goes
  on, and used from the next block once built and checked. Without a C
  compiler (``$CC``, else ``cc`` on the PATH), with ``RNECLI_NO_CACHE`` set, or when the build fails:
  the numpy kernel, silently — the results are the same.
* ``numpy``: never compiled.
* ``compiled``: built (and waited for) on the first call, and used for every call, whatever its
  length. A kernel that cannot be built is a warning, then the numpy kernel.

Building, caching (``$XDG_CACHE_HOME/rnecli/kernels/<key>.so``, the key covering the C text and
:data:`FORMAT`), locking and cancelling: :class:`rnecli.native.Library`.
"""

from __future__ import annotations

import threading
import warnings
from pathlib import Path

import numpy as np

from .. import native
from ..native import ENVIRONMENT, MODES, mode  # noqa: F401  (this module's switch: RNECLI_KERNEL)
from ..tracer import Kernel

# ctypes is imported where used: a small run (numpy kernel only) imports this module and must not pay for it.

#: Bump when the generated C or the calling convention changes (older libraries then match no key).
FORMAT = 1
#: Samples per SIMD vector: 4 doubles on a CPU with AVX2 (one 256-bit register), else 2 (one SSE2 or NEON
#: register). Built for the machine's own CPU (-march=native: twice the registers and 256-bit vectors made
#: the 32-DOF tree's kernel 1.6× faster, and the build 3× shorter, than a baseline x86-64 build); the cache
#: key holds the CPU's feature flags, so a cache folder shared between machines never hands a library to a
#: CPU without its instructions.
LANES_AVX2, LANES_OTHER = 4, 2
#: In auto mode, calls with less work (samples × kernel lines: ~10 ms of numpy kernel, 20 000 samples of
#: the 7-DOF arm) use the numpy kernel: loading and checking a library costs a few milliseconds.
MIN_WORK = 2e7
#: numpy-kernel work (samples × kernel lines) a process does before a build is worth starting in auto
#: mode: ~0.05–0.1 s of kernel time (100 000 samples of the 7-DOF arm), so a small run never invokes
#: the compiler.
COMPILE_WORK = 1e8
#: Samples of the self-check: two whole vectors and a partial one (the tail's clamped lanes).
CHECK_SAMPLES = 2 * LANES_AVX2 + 3

_BINARY = {"add": "+", "subtract": "-", "multiply": "*", "divide": "/"}
_UFUNCS = {"add": np.add, "subtract": np.subtract, "multiply": np.multiply, "divide": np.divide,
           "negative": np.negative, "tan": np.tan}
_SERIES = ("q", "qd", "qdd", "g", "bf", "bm")  # run_blocks' input series, in order (the row names' prefixes)


def _is_slot(name) -> bool:
    """Whether an operand is a scratch row ``w<k>`` (inputs and outputs have an underscore)."""
    return isinstance(name, str) and name[:1] == "w" and name[1:].isdigit()


# --- the C text ------------------------------------------------------------------------------------


def _literal(x: float) -> str:
    """A double as an exact C literal (hexadecimal: no decimal rounding on the way)."""
    if x != x:
        return '__builtin_nan("")'
    if x in (float("inf"), float("-inf")):
        return "__builtin_inf()" if x > 0 else "(-__builtin_inf())"
    return f"({x.hex()})"


class Translation:
    """A kernel's C text and how to feed it: ``inputs`` (row names, the ``tan_k`` rows last), ``outputs``
    and the ``prelude`` — the numpy operations that compute the tan rows — as
    ``(ufunc, operands, result)`` with operands ``("in", name)``, ``("w", slot)``, ``("tan", k)`` or
    ``("k", float)`` and results ``("w", slot)`` or ``("tan", k)``."""

    def __init__(self, kernel: Kernel, lanes: int):
        ops = kernel.ops
        # Each slot's defining line at each point (slots are reused by liveness): the backward slices of
        # the tan lines, which the prelude runs in numpy, in program order.
        defined: dict = {}
        depends: list = []
        tans: dict = {}  # line → k
        for at, (op, args) in enumerate(ops):
            if op in ("copyto", "fill"):
                depends.append(())
                continue
            operands, result = args[:-1], args[-1]
            depends.append(tuple(defined[a] for a in operands if _is_slot(a)))
            if op == "tan":
                tans[at] = len(tans)
            if _is_slot(result):
                defined[result] = at
        wanted: set = set()
        stack = list(tans)
        while stack:
            at = stack.pop()
            if at not in wanted:
                wanted.add(at)
                stack.extend(depends[at])
        self.prelude = []
        current: dict = {}  # slot → ("w", slot) or ("tan", k): what reading it means in the prelude
        for at in sorted(wanted):
            op, args = ops[at]
            if op not in _UFUNCS:
                raise ValueError(f"no numpy prelude for {op!r}")
            operands = tuple(self._ref(a, current) for a in args[:-1])
            result = ("tan", tans[at]) if at in tans else ("w", args[-1])
            current[args[-1]] = result
            self.prelude.append((op, operands, result))
        self.n_tans = len(tans)

        used = {a for _, args in ops for a in args if isinstance(a, str)}
        self.inputs = [name for name in kernel.inputs if name in used] + [f"tan_{k}" for k in range(len(tans))]
        self.outputs: list = []
        body = []
        slots = sorted({a for _, args in ops for a in args if _is_slot(a)},
                       key=lambda s: int(s[1:]))

        def value(a) -> str:
            return _literal(a) if isinstance(a, float) else a

        def store(name: str, text: str) -> str:
            if name not in self.outputs:
                self.outputs.append(name)
            k = self.outputs.index(name)
            return f"ST(o{k}, os{k}, {text});"
        for at, (op, args) in enumerate(ops):
            if op in _BINARY:
                a, b, out = args
                body.append(f"{out} = {value(a)} {_BINARY[op]} {value(b)};")
            elif op == "negative":
                body.append(f"{args[1]} = -{value(args[0])};")
            elif op == "tan":
                body.append(f"{args[1]} = tan_{tans[at]};")
            elif op == "copyto":
                body.append(store(args[0], value(args[1])))
            elif op == "negate_to":
                body.append(store(args[1], f"-{value(args[0])}"))
            elif op == "fill":
                body.append(store(args[0], f"BROADCAST({_literal(float(args[1]))})"))
            else:
                raise ValueError(f"no C translation for {op!r}")
        head = [f"const double *const p{k} = in[{k}]; const ptrdiff_t s{k} = is[{k}];"
                for k in range(len(self.inputs))]
        head += [f"double *const o{k} = out[{k}]; const ptrdiff_t os{k} = ostride[{k}];"
                 for k in range(len(self.outputs))]
        loads = [f"const v {name} = {'-' if name.startswith('g_') else ''}LD(p{k}, s{k});"
                 for k, name in enumerate(self.inputs)]
        indent = "\n        "
        self.text = f"""/* rnecli's compiled N–E kernel: {kernel.n_lines} numpy-kernel lines, format {FORMAT}. */
#include <stddef.h>
typedef double v __attribute__((vector_size({8 * lanes})));
#define LD(p, s) ((v){{{", ".join(f"(p)[i{k} * (s)]" for k in range(lanes))}}})
#define ST(p, s, x) do {{ const v x_ = (x); {" ".join(f"(p)[i{k} * (s)] = x_[{k}];" for k in range(lanes))} }} while (0)
#define BROADCAST(c) ((v){{{", ".join("(c)" for _ in range(lanes))}}})

void rnecli_kernel(const double *const *in, const ptrdiff_t *is, double *const *out, const ptrdiff_t *ostride,
                   ptrdiff_t T)
{{
    {indent[4:].join(head)}
    for (ptrdiff_t t = 0; t < T; t += {lanes}) {{
        /* Lanes past the end repeat the last sample: they compute and store its values again. */
        const ptrdiff_t i0 = t{"".join(f", i{k} = t + {k} < T ? t + {k} : T - 1" for k in range(1, lanes))};
        {indent.join(loads)}
        {"v " + ", ".join(slots) + ";" if slots else ""}
        {indent.join(body)}
    }}
}}
"""

    @staticmethod
    def _ref(a, current: dict):
        if isinstance(a, float):
            return ("k", a)
        if _is_slot(a):
            return current[a]
        return ("in", a)


# --- feeding it ------------------------------------------------------------------------------------


def _parse(name: str) -> tuple:
    array, *index = name.split("_")
    return (array, *(int(i) for i in index))


def _column(series, column: int):
    """(array, column within it) of ``series`` (a (T, w) array or a tuple of column parts)."""
    if not isinstance(series, tuple):
        return series, column
    for part in series:
        width = part.shape[1]
        if column < width:
            return part, column
        column -= width
    raise IndexError("column past the series' width")


def _readable(array: np.ndarray, stop: int) -> bool:
    """Whether C may read/write ``array`` in place: native float64, element-aligned, ≥ ``stop`` rows."""
    return (array.dtype == np.float64 and array.dtype.isnative and array.shape[0] >= stop
            and array.ctypes.data % 8 == 0 and all(s % 8 == 0 for s in array.strides))


class Native:
    """A loaded compiled kernel: :meth:`run` is :func:`rnecli.dynamics.blocks.run_blocks` with it."""

    def __init__(self, function, translation: Translation):
        self.function = function
        self.translation = translation
        self._inputs = [_parse(name) for name in translation.inputs[:len(translation.inputs) - translation.n_tans]]
        self._outputs = [_parse(name) for name in translation.outputs]

    def _places(self, inputs, outputs, stop: int):
        """Each input row's and output row's (address of sample 0, stride in doubles), or None when an
        array cannot be used in place."""
        series = dict(zip(_SERIES, inputs))
        results = dict(zip(("tau", "fo", "mo"), outputs))
        places = []
        for table, parsed in ((series, self._inputs), (results, self._outputs)):
            for kind, *index in parsed:
                source = table[kind]
                if source is None:
                    return None
                if kind in ("q", "qd", "qdd", "g", "tau"):
                    array, column = _column(source, index[0]) if kind != "g" else (source, index[0])
                    if not _readable(array, stop) or column >= array.shape[1]:
                        return None
                    offset = column * array.strides[1]
                else:  # (T, n, 3): body loads, joint force and moment
                    array = source
                    if not _readable(array, stop) or index[0] >= array.shape[1] or index[1] >= array.shape[2]:
                        return None
                    offset = index[0] * array.strides[1] + index[1] * array.strides[2]
                places.append((array.ctypes.data + offset, array.strides[0] // 8))
        return places

    def run(self, inputs, outputs, start: int, stop: int, block: int) -> bool:
        """Samples ``start:stop`` (the arguments of ``run_blocks``), ``block`` at a time. False (nothing
        done) when some array cannot be read in place: the caller runs the numpy kernel instead."""
        places = self._places(inputs, outputs, stop)
        if places is None:
            return False
        n_in = len(self._inputs)
        n_tans = self.translation.n_tans
        base = np.array([p[0] for p in places], np.int64)
        stride = np.array([p[1] for p in places], np.int64)
        in_addr = np.empty(n_in + n_tans, np.int64)
        in_stride = np.ones(n_in + n_tans, np.int64)
        in_stride[:n_in] = stride[:n_in]
        out_addr = np.empty(len(places) - n_in, np.int64)
        out_stride = np.ascontiguousarray(stride[n_in:])
        series = dict(zip(_SERIES, inputs))
        buffers: dict = {}  # block length → (tan rows, prelude rows): this call's own, so calls may run in threads
        # Block by block, as the numpy kernel: the tan rows and the prelude's temporaries then stay in the
        # cache (calls of 32768 samples were 1.3× slower on the 32-DOF tree, and no faster on the arm).
        for first in range(start, stop, block):
            last = min(first + block, stop)
            size = last - first
            np.add(base[:n_in], first * 8 * stride[:n_in], out=in_addr[:n_in])
            np.add(base[n_in:], first * 8 * stride[n_in:], out=out_addr)
            if n_tans:
                tans = self._prelude(series, first, last, buffers)
                in_addr[n_in:] = tans.ctypes.data + 8 * size * np.arange(n_tans)
            self.function(in_addr.ctypes.data, in_stride.ctypes.data, out_addr.ctypes.data,
                          out_stride.ctypes.data, size)
        return True

    def _prelude(self, series, first: int, last: int, buffers: dict) -> np.ndarray:
        """The tan rows of samples ``first:last``, computed by numpy as the numpy kernel computes them."""
        size = last - first
        if size not in buffers:
            buffers[size] = (np.empty((self.translation.n_tans, size)), {})
        tans, rows = buffers[size]

        def operand(ref):
            kind, x = ref
            if kind == "k":
                return x
            if kind == "tan":
                return tans[x]
            if kind == "w":
                return rows[x]
            name, *index = _parse(x)
            if name == "g":
                return np.negative(series["g"][first:last, index[0]])
            if name in ("bf", "bm"):
                return series[name][first:last, index[0], index[1]]
            array, column = _column(series[name], index[0])
            return array[first:last, column]
        for op, operands, (kind, x) in self.translation.prelude:
            if kind == "tan":
                target = tans[x]
            else:
                if x not in rows:
                    rows[x] = np.empty(size)
                target = rows[x]
            _UFUNCS[op](*(operand(ref) for ref in operands), out=target)
        return tans


# --- loading, checking ---------------------------------------------------------------------------


def _load(path: Path, translation: Translation) -> Native:
    import ctypes

    library = ctypes.CDLL(str(path))
    function = library.rnecli_kernel
    function.restype = None
    function.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_ssize_t]
    return Native(function, translation)


def _sample_inputs(kernel: Kernel, samples: int):
    """Deterministic inputs for the self-check, with the widths the kernel's row names need."""
    names = [_parse(name) for name in kernel.inputs]
    seed = iter(range(1, 7))

    def width(kind: str) -> int:
        return 1 + max((i[0] for k, *i in names if k == kind), default=-1)

    def values(*shape: int, scale: float = 3.0) -> np.ndarray:
        """Irregular values in (−scale, scale), a different sequence per call (numpy.random is not
        imported: ~20 ms of a run)."""
        k = np.arange(int(np.prod(shape)), dtype=float).reshape(shape)
        return scale * np.sin(k * (0.754877666 + next(seed)) + 0.5)
    q, qd, qdd = (values(samples, max(width(k), 1)) for k in ("q", "qd", "qdd"))
    q[0] = 0.0  # a zero angle: tan(0) = 0 exactly
    g = values(samples, 3, scale=15.0) if width("g") else None
    n_loads = max(width("bf"), width("bm"))
    bf = values(samples, n_loads, 3) if n_loads else None
    bm = values(samples, n_loads, 3) if n_loads else None
    return q, qd, qdd, g, bf, bm


def _reference(kernel: Kernel, inputs, n_tau: int, n_force: int):
    """The numpy kernel's outputs on ``inputs`` (one block)."""
    q, qd, qdd, g, bf, bm = inputs
    size = q.shape[0]
    tau = np.empty((n_tau, size))
    fo = np.empty((n_force, 3, size)) if n_force else None
    mo = np.empty((n_force, 3, size)) if n_force else None
    scratch = [np.empty(size) for _ in range(kernel.n_buffers)]
    g_rows = None if g is None else np.ascontiguousarray(-g.T)
    kernel.function(np.ascontiguousarray(q.T), np.ascontiguousarray(qd.T), np.ascontiguousarray(qdd.T), g_rows,
                    bf, bm, tau, fo, mo, scratch)
    return tau.T, None if fo is None else fo.transpose(2, 0, 1), None if mo is None else mo.transpose(2, 0, 1)


def self_check(native: Native, kernel: Kernel) -> bool:
    """Whether ``native`` gives the numpy kernel's outputs bit for bit on a few samples."""
    inputs = _sample_inputs(kernel, CHECK_SAMPLES)
    outputs = [_parse(name) for name in native.translation.outputs]
    n_tau = 1 + max((i[0] for k, *i in outputs if k == "tau"), default=-1)
    n_force = 1 + max((i[0] for k, *i in outputs if k in ("fo", "mo")), default=-1)
    expected = _reference(kernel, inputs, n_tau, n_force)
    got = (np.full((CHECK_SAMPLES, n_tau), np.nan),
           np.full((CHECK_SAMPLES, n_force, 3), np.nan) if n_force else None,
           np.full((CHECK_SAMPLES, n_force, 3), np.nan) if n_force else None)
    if not native.run(inputs, got, 0, CHECK_SAMPLES, CHECK_SAMPLES):
        return False
    for a, b in zip(expected, got):
        if a is None or b is None:
            if (a is None) != (b is None):
                return False
        elif not (a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))):
            return False
    return True


_states: dict = {}
_states_lock = threading.Lock()


def _state(kernel: Kernel) -> native.Library | None:
    if not kernel.ops:
        return None
    key = kernel.source
    state = _states.get(key)
    if state is None:
        with _states_lock:
            state = _states.get(key)
            if state is None:
                try:
                    translation = Translation(kernel, LANES_AVX2 if "avx2" in native.cpu_features().split()
                                              else LANES_OTHER)
                    state = native.Library(translation.text, what="compiled kernel", version=FORMAT,
                                           load=lambda path: _load(path, translation),
                                           check=lambda loaded: self_check(loaded, kernel))
                except (ValueError, OSError, RuntimeError, KeyError):  # an operation without a C
                    return None  # translation, or no home folder for the cache: numpy only
                _states[key] = state
    return state


def cancel_builds() -> None:
    """Stop the builds this process started (:func:`rnecli.native.cancel_builds`: every library's)."""
    native.cancel_builds()


def prepare(kernel: Kernel, samples: int) -> None:
    """Count a call of ``samples`` samples towards building ``kernel`` (auto mode), or build it now
    (compiled mode). Called once per call, before its blocks run, by the process that owns the call."""
    chosen = mode()
    if chosen == "numpy" or (chosen == "auto" and samples * kernel.n_lines < MIN_WORK) or samples == 0:
        return
    if not native.available():
        if chosen == "compiled":
            warnings.warn("RNECLI_KERNEL=compiled: the numpy kernel is used, the cache is off (RNECLI_NO_CACHE)",
                          RuntimeWarning, stacklevel=2)
        return
    state = _state(kernel)
    if state is None:
        return
    with state.lock:
        state.consider(samples * kernel.n_lines, COMPILE_WORK, chosen)
        if chosen == "compiled" and state.loaded is None:
            warnings.warn(f"RNECLI_KERNEL=compiled: the numpy kernel is used, {state.failed or 'no library'}",
                          RuntimeWarning, stacklevel=2)


def ready(kernel: Kernel, samples: int) -> Native | None:
    """The compiled form of ``kernel`` to run a call of ``samples`` samples with, or None (numpy)."""
    chosen = mode()
    if chosen == "numpy" or samples == 0:
        return None
    state = _states.get(kernel.source)
    if state is not None and state.loaded is not None:
        # Loaded already (this run's earlier calls): any call is sooner in it, however short. (A
        # long run's last, partial chunk went to the numpy kernel, ~35 ms for 17 000 samples here.)
        return state.loaded
    if chosen == "auto" and samples * kernel.n_lines < MIN_WORK:
        return None  # a short call does not load or build a library for itself
    if not native.available():
        return None
    state = _state(kernel)
    if state is None or state.failed is not None:
        return None
    with state.lock:
        if state.loaded is None and state.failed is None:
            state.probe()
        return state.loaded


def forget() -> None:
    """Forget what this process knows of compiled kernels (for tests: a changed ``$CC`` or cache folder)."""
    with _states_lock:
        for state in _states.values():
            native.forget(state)
        _states.clear()


def status(kernel: Kernel) -> str:
    """One line on ``kernel``'s compiled form in this process (for ``--verbose`` and tests)."""
    state = _states.get(kernel.source)
    if state is None:
        return "numpy kernel (not compiled in this process)"
    if state.loaded is not None:
        return f"compiled kernel {state.path}"
    if state.failed is not None:
        return f"numpy kernel: {state.failed}"
    if state.builder is not None and state.builder.is_alive():
        return "numpy kernel while the compiled one builds"
    return "numpy kernel"
