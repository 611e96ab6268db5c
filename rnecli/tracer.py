"""Symbolic element-wise values, and the compiler that turns what was done with them into one Python function.

The fast Newton–Euler kernel (:mod:`rnecli.dynamics.recursion`) and the joint kinds' steps
(:mod:`rnecli.joints`) are written once, as ordinary arithmetic on :class:`Scalar` rows and
:class:`Vec` vectors: ``a + b``, ``a - b``, ``-a``, ``a * b``, :func:`cross` ``(a, b)`` and a constant
numpy matrix times a vector, ``M @ v``. Nothing is computed while that code runs. Each operation is
either folded — a zero (``None`` inside a :class:`Scalar`) annihilates or vanishes, constants (floats,
the same for every sample) combine, a negation is carried as a sign and never materialised — or
recorded in a :class:`Program` as one numpy ufunc call on (N,) rows of a block of N samples.
:func:`compile_program` then writes the recorded calls out as one straight-line Python function,
each intermediate in a preallocated ``out=`` buffer assigned by liveness, so the working set stays in
cache. :attr:`Kernel.source` is that function's text: what runs is readable.

Folding rules (they fix the generated code, so results are reproducible bit for bit):

* ``0 + x = x``, ``0 · x = 0``, ``c₁ ∘ c₂`` is computed for two constants, ``x · 1 = x``, ``x · (−1) = −x``;
* ``(−a) + b = b − a``, ``(−a) + (−b) = −(a + b)``, signs of products move to the product;
* ``M @ v`` skips zero coefficients and zero entries, sums the constant entries' contribution into one
  constant added last, and needs no multiplication for a ±1 coefficient. A multiplication by the
  constant 0.0 is not folded (only a structural zero is): 0.0·x is NaN for x = ±inf.

This module knows nothing of robots; it imports only numpy.
"""

from __future__ import annotations

from typing import Callable, Iterable, NamedTuple, cast

import numpy as np


class _Sym:
    """A traced (N,) row: an intermediate (``name`` None, given a buffer at compile time) or an input
    or output row of the block (``name`` set). It does not refer to its program (the program's code
    refers to it): a finished trace is freed at once, not left to the cyclic garbage collector."""

    __slots__ = ("id", "name")

    def __init__(self, id_: int, name: str | None = None):
        self.id = id_
        self.name = name


class _Neg:
    """The negation of a traced row, kept symbolic: the operation that consumes it flips a sign instead."""

    __slots__ = ("x",)

    def __init__(self, x: _Sym):
        self.x = x


# A raw value is None (identically zero), a float (the same for every sample), a _Sym or a _Neg. The
# folding functions take the program that records what cannot be folded (None while nothing is traced:
# then every value is a constant or zero and nothing is ever recorded).


def _negated(a):
    if a is None or isinstance(a, float):
        return None if a is None else -a
    return a.x if isinstance(a, _Neg) else _Neg(a)


def _plus(program, a, b):
    if a is None:
        return b
    if b is None:
        return a
    if isinstance(a, float) and isinstance(b, float):
        return a + b
    if isinstance(a, _Neg) and isinstance(b, _Neg):
        return _Neg(program.emit("add", a.x, b.x))
    if isinstance(a, _Neg):
        return program.emit("subtract", b, a.x)
    if isinstance(b, _Neg):
        return program.emit("subtract", a, b.x)
    return program.emit("add", a, b)


def _times(program, a, b):
    if a is None or b is None:
        return None
    if isinstance(a, float) and isinstance(b, float):
        return a * b
    if isinstance(a, float):
        a, b = b, a
    sign = False
    if isinstance(a, _Neg):
        a, sign = a.x, not sign
    if isinstance(b, _Neg):
        b, sign = b.x, not sign
    if isinstance(b, float):
        if sign:
            b, sign = -b, False
        if b == 1.0:
            return a
        if b == -1.0:
            return _Neg(a)
    out = program.emit("multiply", a, b)
    return _Neg(out) if sign else out


def _dot(program, row, xs):
    """Σ row[k]·xs[k] on raw values: zero coefficients and zero values skipped, constant values summed
    into one constant added last, ±1 coefficients without a multiplication."""
    constant = 0.0
    terms = []
    for c, x in zip(row, xs):
        c = float(c)
        if c == 0.0 or x is None:
            continue
        if isinstance(x, float):
            constant += c * x
        else:
            terms.append((c, x))
    out = None
    for c, x in terms:
        out = _plus(program, out, _times(program, x, c))
    return _plus(program, out, constant if constant != 0.0 else None)


def _raw(x):
    if isinstance(x, Scalar):
        return x.raw
    return None if x is None else float(x)


def _program(*values):
    """The program of the first traced value among ``values`` (None if they are all constants)."""
    for x in values:
        if isinstance(x, Scalar) and x.program is not None:
            return x.program
    return None


class Scalar:
    """One traced row of a block: zero, a constant, an array of the block, or the negation of one.
    Arithmetic with other scalars and with Python numbers folds or records (see the module docstring)."""

    __slots__ = ("raw", "program")
    __array_ufunc__ = None  # numpy defers to our operators

    def __init__(self, raw=None, program: "Program | None" = None):
        self.raw = raw
        self.program = program

    @property
    def is_zero(self) -> bool:
        return self.raw is None

    def __add__(self, other):
        program = _program(self, other)
        return Scalar(_plus(program, self.raw, _raw(other)), program)

    def __radd__(self, other):
        program = _program(self, other)
        return Scalar(_plus(program, _raw(other), self.raw), program)

    def __sub__(self, other):
        program = _program(self, other)
        return Scalar(_plus(program, self.raw, _negated(_raw(other))), program)

    def __rsub__(self, other):
        program = _program(self, other)
        return Scalar(_plus(program, _raw(other), _negated(self.raw)), program)

    def __neg__(self):
        return Scalar(_negated(self.raw), self.program)

    def __mul__(self, other):
        if isinstance(other, Vec):
            return other.__rmul__(self)
        program = _program(self, other)
        return Scalar(_times(program, self.raw, _raw(other)), program)

    def __rmul__(self, other):
        program = _program(self, other)
        return Scalar(_times(program, _raw(other), self.raw), program)


ZERO = Scalar(None)


def _scalar(x) -> Scalar:
    return x if isinstance(x, Scalar) else Scalar(_raw(x))


class Vec:
    """A vector of traced scalars (3 for a motion or a force; 6 where a constant (3, 6) matrix acts on
    two vectors at once: ``L @ Vec(*a, *b)``). Component-wise ``+``, ``-``, unary ``-``, ``*`` by a
    scalar; ``M @ v`` for a constant numpy matrix (a vector) or row (a scalar)."""

    __slots__ = ("items",)
    __array_ufunc__ = None  # ndarray @ Vec calls Vec.__rmatmul__

    def __init__(self, *items):
        self.items = tuple(_scalar(x) for x in items)

    @classmethod
    def zero(cls, n: int = 3) -> "Vec":
        return cls(*([ZERO] * n))

    def __iter__(self):
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, k: int) -> Scalar:
        return self.items[k]

    def __add__(self, other: "Vec") -> "Vec":
        return Vec(*(a + b for a, b in zip(self.items, other.items)))

    def __sub__(self, other: "Vec") -> "Vec":
        return Vec(*(a - b for a, b in zip(self.items, other.items)))

    def __neg__(self) -> "Vec":
        return Vec(*(-a for a in self.items))

    def __mul__(self, s) -> "Vec":
        return Vec(*(a * s for a in self.items))

    def __rmul__(self, s) -> "Vec":
        return Vec(*(s * a for a in self.items))

    def __rmatmul__(self, matrix):
        xs = [a.raw for a in self.items]
        program = _program(*self.items)
        matrix = np.asarray(matrix)
        if matrix.ndim == 1:
            return Scalar(_dot(program, matrix, xs), program)
        return Vec(*(Scalar(_dot(program, row, xs), program) for row in matrix))


def cross(a: Vec, b: Vec) -> Vec:
    """a × b, component by component (each component's two products, then their difference)."""
    return Vec(a[1] * b[2] - a[2] * b[1],
               a[2] * b[0] - a[0] * b[2],
               a[0] * b[1] - a[1] * b[0])


def sincos(q: Scalar) -> tuple[Scalar, Scalar]:
    """sin q, cos q from one tan(q/2): s = 2t/(1+t²), c = (1−t²)/(1+t²) = 2/(1+t²) − 1. numpy's tan costs a
    fraction of its sin and cos; tan(q/2) of a double is finite, so no angle needs special care.
    Agrees with np.sin/np.cos to ~2e-16 absolute. Recorded as written (no folding): ``q`` is an input."""
    program = q.program
    assert program is not None, "sincos of a constant"
    t = program.emit("tan", program.emit("multiply", q.raw, 0.5))
    inv2 = program.emit("divide", 2.0, program.emit("add", program.emit("multiply", t, t), 1.0))  # 2/(1+t²)
    return Scalar(program.emit("multiply", t, inv2), program), Scalar(program.emit("subtract", inv2, 1.0), program)


class Program:
    """The element-wise operations of one kernel, in order, with its named input and output rows."""

    def __init__(self) -> None:
        self.code: list = []  # (ufunc name, output _Sym or output row name, operands)
        self.count = 0
        self.inputs: dict = {}

    def _new(self, name=None) -> _Sym:
        self.count += 1
        return _Sym(self.count, name)

    def emit(self, ufunc: str, *args) -> _Sym:
        out = self._new()
        self.code.append((ufunc, out, args))
        return out

    def input(self, name: str) -> Scalar:
        """The input row ``name``: ``q_3`` is q[3] (joint 3's positions), ``bf_3_1`` is bf[:, 3, 1],
        ``g_0`` is g[0]."""
        if name not in self.inputs:
            self.inputs[name] = self._new(name)
        return Scalar(self.inputs[name], self)

    def inputs_of(self, names: Iterable[str]) -> Vec:
        return Vec(*(self.input(name) for name in names))

    def store(self, name: str, value: Scalar) -> None:
        """Write ``value`` into the output row ``name`` (``tau_3`` is tau[3], ``fo_3_1`` is fo[3, 1])."""
        raw = value.raw
        if isinstance(raw, _Neg):
            self.code.append(("negate_to", name, (raw.x,)))
        elif isinstance(raw, _Sym):
            self.code.append(("copyto", name, (raw,)))
        else:
            self.code.append(("fill", name, (0.0 if raw is None else raw,)))


class Kernel(NamedTuple):
    """A compiled program: ``function(q, qd, qdd, g, bf, bm, tau, fo, mo, W)`` computes one block in
    place, ``W`` being ``n_buffers`` scratch rows of the block's length; ``source`` is its text.
    ``ops`` is the same code as data, one ``(operation, operands)`` per line of ``source`` — operands
    are row names (``q_3``, ``w7``, ``tau_0``) or float constants, the result last for a ufunc — and
    ``inputs`` the input row names: what another backend (:mod:`rnecli.dynamics.compiled`) translates."""

    function: Callable[..., None]
    n_buffers: int
    n_lines: int
    source: str
    ops: tuple = ()
    inputs: tuple = ()


_UFUNCS = {"add": "_add", "subtract": "_sub", "multiply": "_mul", "negative": "_neg", "tan": "_tan",
           "divide": "_div"}


def compile_program(program: Program) -> Kernel:
    """Straight-line Python over numpy ufuncs, with each intermediate given a scratch buffer by
    liveness (a buffer is reused as soon as its value is dead, so the working set stays small)."""
    code = program.code
    used: set[int] = set()
    live_code = []
    for instruction in reversed(code):  # drop operations whose result nobody reads
        kind, out, args = instruction
        if isinstance(out, _Sym) and out.id not in used:
            continue
        live_code.append(instruction)
        used.update(a.id for a in args if isinstance(a, _Sym))
    live_code.reverse()
    last = {}
    for k, (_, _, args) in enumerate(live_code):
        for a in args:
            if isinstance(a, _Sym):
                last[a.id] = k
    free: list = []
    buffer_of: dict = {}
    n_buffers = 0
    lines = []
    ops: list[tuple[str, tuple]] = []  # the lines as data: (operation, operands), with constants as floats

    constants: dict = {}

    def operand(a):
        if isinstance(a, _Sym):
            return a.name if a.name is not None else f"w{buffer_of[a.id]}"
        # A 0-d array: numpy takes it faster than a Python float, and computes the same.
        return constants.setdefault(float(a), f"k{len(constants)}")
    for k, (kind, out, args) in enumerate(live_code):
        text = [operand(a) for a in args]
        values = [(a.name or f"w{buffer_of[a.id]}") if isinstance(a, _Sym) else float(a) for a in args]
        for a in args:  # operands dead after this operation give their buffer to its result
            if isinstance(a, _Sym) and a.name is None and last[a.id] == k and a.id in buffer_of:
                free.append(buffer_of.pop(a.id))
        if kind == "copyto":
            lines.append(f"_copyto({out}, {text[0]})")
            ops.append(("copyto", (out, values[0])))
        elif kind == "negate_to":
            lines.append(f"_neg({text[0]}, {out})")
            ops.append(("negate_to", (values[0], out)))
        elif kind == "fill":
            lines.append(f"{out}.fill({text[0]})")
            ops.append(("fill", (out, values[0])))
        else:
            if free:
                slot = free.pop()
            else:
                slot = n_buffers
                n_buffers += 1
            buffer_of[out.id] = slot
            lines.append(f"{_UFUNCS[kind]}({', '.join(text)}, w{slot})")
            ops.append((kind, (*values, f"w{slot}")))
    prelude = ["def kernel(q, qd, qdd, g, bf, bm, tau, fo, mo, W):"]
    if n_buffers:
        prelude.append("    " + ", ".join(f"w{k}" for k in range(n_buffers)) + ", = W")
    names = list(program.inputs) + sorted({out for kind, out, _ in live_code
                                           if kind in ("copyto", "negate_to", "fill")})
    for name in names:  # q_3 = q[3]; bf_3_1 = bf[:, 3, 1]; fo_3_1 = fo[3, 1]; g_0 = g[0]
        array, *index = name.split("_")
        prelude.append(f"    {name} = {array}[{':, ' if array in ('bf', 'bm') else ''}{', '.join(index)}]")
    source = "\n".join(prelude + ["    " + line for line in lines]) + "\n"
    function = _Deferred(source, constants, tuple(ops), names)
    return Kernel(cast(Callable[..., None], function), n_buffers, len(lines), source, tuple(ops),
                  tuple(program.inputs))


#: Calls of a kernel run op by op (:class:`_Deferred`) before its source is compiled.
INTERPRETED_CALLS = 8
_NUMPY: dict[str, Callable] = {"_add": np.add, "_sub": np.subtract, "_mul": np.multiply, "_neg": np.negative,
                               "_tan": np.tan, "_div": np.divide, "_copyto": np.copyto}


class _Deferred:
    """A kernel's function: its first :data:`INTERPRETED_CALLS` calls run its operations from
    ``ops`` one by one, then its source is compiled and runs. Why: compiling the source of a robot's
    kernel (~1000 lines) takes ~15 ms, more than a small run's whole dynamics; running the same
    operations from data costs ~1.5 ms more per call than the compiled function, so a short run never
    compiles and a long one compiles after a few blocks. Both make the same numpy calls on the same
    operands (constants as the same 0-d arrays) in the same order: the same bits."""

    def __init__(self, source: str, constants: dict, ops: tuple, names: list):
        self._source, self._ops, self._names = source, ops, names
        # constants: {value: name}, as the source names them. The same 0-d arrays both ways; a value
        # equal to another (-0.0 and 0.0) is the one the source names, as a dict lookup finds it.
        self._by_value = {value: np.array(value) for value in constants}
        self._constants = {name: self._by_value[value] for value, name in constants.items()}
        self._calls = 0
        self._compiled: Callable[..., None] | None = None

    def _compile(self) -> Callable[..., None]:
        if self._compiled is None:  # (two threads may both compile: the same function either way)
            namespace: dict = dict(_NUMPY)
            namespace.update(self._constants)
            exec(compile(self._source, "<rnecli rnea kernel>", "exec"), namespace)
            self._compiled = namespace["kernel"]
        return self._compiled

    def __call__(self, q, qd, qdd, g, bf, bm, tau, fo, mo, W) -> None:
        if self._compiled is not None or self._calls >= INTERPRETED_CALLS:
            return self._compile()(q, qd, qdd, g, bf, bm, tau, fo, mo, W)
        self._calls += 1
        arrays = {"q": q, "qd": qd, "qdd": qdd, "g": g, "bf": bf, "bm": bm, "tau": tau, "fo": fo, "mo": mo}
        rows: dict = {f"w{k}": row for k, row in enumerate(W)}
        for name in self._names:  # as the source's prelude: q_3 = q[3]; bf_3_1 = bf[:, 3, 1]; fo_3_1 = fo[3, 1]
            array, *index = name.split("_")
            at = tuple(int(i) for i in index)
            rows[name] = arrays[array][(slice(None), *at) if array in ("bf", "bm") else at]
        by_value = self._by_value
        ufuncs = _INTERPRETED

        def operand(a):
            if isinstance(a, str):
                return rows[a]
            constant = by_value.get(a)  # (a NaN is no dict key: its own 0-d array, the same value)
            return np.array(a) if constant is None else constant
        for kind, args in self._ops:
            if kind == "copyto":
                np.copyto(rows[args[0]], operand(args[1]))
            elif kind == "negate_to":
                np.negative(operand(args[0]), rows[args[1]])
            elif kind == "fill":
                rows[args[0]].fill(operand(args[1]))  # (the source's constant: of ±0, the one it names)
            else:
                ufuncs[kind](*(operand(a) for a in args[:-1]), rows[args[-1]])
        return None


_INTERPRETED = {kind: _NUMPY[name] for kind, name in _UFUNCS.items()}  # by operation: the same ufuncs
