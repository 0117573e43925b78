"""A recorded sequence of numpy operations, replayed into preallocated buffers.

The recursion of :mod:`ftlog.dynamics.rnea` is the same few hundred elementwise operations
for every block of frames of a session; only the data change. Run once on symbols
(:class:`Sym`, which records each ``+``, ``-``, ``*`` and negation instead of computing it,
while :mod:`ftlog.dynamics.vec3` folds the constants as usual), it becomes a :class:`Tape`:
a flat list of ufunc calls whose intermediate results share a few buffers, reused as soon
as their last reader has run. Replaying it costs one ufunc call per operation and no
allocation, and the buffers stay in the core's cache between operations.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Union

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
Operand = Union["Sym", float]
_Call = tuple[Callable[..., F64], tuple[Union[F64, float], ...], F64]  # noqa: UP007


class Sym:
    """A value of the recording: an input, or the result of one recorded operation."""

    __slots__ = ("index", "tape")

    def __init__(self, tape: Tape, index: int) -> None:
        self.tape, self.index = tape, index

    def __add__(self, o: Operand) -> Sym:
        return self.tape.record(np.add, self, o)

    def __radd__(self, o: Operand) -> Sym:
        return self.tape.record(np.add, o, self)

    def __sub__(self, o: Operand) -> Sym:
        return self.tape.record(np.subtract, self, o)

    def __rsub__(self, o: Operand) -> Sym:
        return self.tape.record(np.subtract, o, self)

    def __mul__(self, o: Operand) -> Sym:
        return self.tape.record(np.multiply, self, o)

    def __rmul__(self, o: Operand) -> Sym:
        return self.tape.record(np.multiply, o, self)

    def __neg__(self) -> Sym:
        return self.tape.record(np.negative, self)


class Tape:
    """Operations recorded on ``n_inputs`` input rows, then :meth:`finish`-ed with the
    outputs; :meth:`run` replays them on arrays of any length."""

    def __init__(self, n_inputs: int) -> None:
        self.n_inputs = n_inputs
        self.inputs = [Sym(self, i) for i in range(n_inputs)]
        self._ops: list[tuple[Callable[..., F64], tuple[Operand, ...]]] = []
        self._program: list[tuple[Callable[..., F64], tuple[int | float, ...], int]] = []
        self._outputs: list[int | float] = []
        self._n_regs = 0
        self._local = threading.local()  # each thread's bound programs, gone with it

    def _negated(self, x: Operand) -> Sym | None:
        """What ``x`` is the negation of, if it is one."""
        if isinstance(x, Sym) and x.index >= self.n_inputs:
            f, args = self._ops[x.index - self.n_inputs]
            if f is np.negative:
                a = args[0]
                assert isinstance(a, Sym)
                return a
        return None

    def record(self, f: Callable[..., F64], *args: Operand) -> Sym:
        """Record ``f(*args)``; a negation is folded into the operation that reads it
        (``a + (-b)`` is ``a - b``, ``(-a)·c`` is ``a·(-c)``, ``-(-a)`` is ``a``; ``(-a)·b``
        is ``-(a·b)``, whose negation may fold in its turn)."""
        if f is np.negative:
            a = self._negated(args[0])
            if a is not None:
                return a
        elif f is np.add or f is np.subtract:
            x, y = args
            ny = self._negated(y)
            if ny is not None:
                return self.record(np.subtract if f is np.add else np.add, x, ny)
            nx = self._negated(x)
            if nx is not None and f is np.add:
                return self.record(np.subtract, y, nx)
        elif f is np.multiply:
            x, y = args
            nx, ny = self._negated(x), self._negated(y)
            if nx is not None and ny is not None:
                return self.record(np.multiply, nx, ny)
            if nx is not None and isinstance(y, float):
                return self.record(np.multiply, nx, -y)
            if ny is not None and isinstance(x, float):
                return self.record(np.multiply, -x, ny)
            if nx is not None:  # -(a·b): the negation may fold further on
                return self.record(np.negative, self.record(np.multiply, nx, y))
            if ny is not None:
                return self.record(np.negative, self.record(np.multiply, x, ny))
        self._ops.append((f, args))
        return Sym(self, self.n_inputs + len(self._ops) - 1)

    @property
    def n_ops(self) -> int:
        """Operations a replay runs."""
        return len(self._program)

    def finish(self, outputs: Sequence[Operand]) -> None:
        """Fix the outputs; drop what they do not need; give each value a register (inputs
        first), reusing a register once its value's last reader has run."""
        need = [False] * (self.n_inputs + len(self._ops))
        for o in outputs:
            if isinstance(o, Sym):
                need[o.index] = True
        for k in range(len(self._ops) - 1, -1, -1):
            if need[self.n_inputs + k]:
                for a in self._ops[k][1]:
                    if isinstance(a, Sym):
                        need[a.index] = True
        last: dict[int, int] = {}
        live = [k for k in range(len(self._ops)) if need[self.n_inputs + k]]
        for pos, k in enumerate(live):
            for a in self._ops[k][1]:
                if isinstance(a, Sym):
                    last[a.index] = pos
        out_idx = {o.index for o in outputs if isinstance(o, Sym)}
        for i in out_idx:
            last[i] = len(live)  # outputs live to the end
        reg = {i: i for i in range(self.n_inputs)}
        free: list[int] = []
        n_regs = self.n_inputs
        for pos, k in enumerate(live):
            f, args = self._ops[k]
            operands = tuple(reg[a.index] if isinstance(a, Sym) else float(a) for a in args)
            for a in args:  # registers whose last reader this is (never an input's)
                if isinstance(a, Sym) and last[a.index] == pos and a.index >= self.n_inputs:
                    r = reg[a.index]
                    if r not in free:
                        free.append(r)
            if free:
                r_out = free.pop()
            else:
                r_out, n_regs = n_regs, n_regs + 1
            reg[self.n_inputs + k] = r_out
            self._program.append((f, operands, r_out))
        self._n_regs = n_regs
        self._outputs = [reg[o.index] if isinstance(o, Sym) else float(o) for o in outputs]
        self._ops = []

    def _bind(self, n: int) -> tuple[list[F64], list[_Call]]:
        """This thread's registers for rows of ``n`` values, and the program bound to them
        (a thread keeps two lengths: its blocks' and the last block's; the registers of a
        long session's every block length would add up to gigabytes)."""
        bound: dict[int, tuple[list[F64], list[_Call]]] | None = getattr(self._local, "bound", None)
        if bound is None:
            bound = self._local.bound = {}
        hit = bound.get(n)
        if hit is not None:
            return hit
        regs = [np.empty(n) for _ in range(self._n_regs)]
        calls: list[_Call] = []
        for f, operands, r in self._program:
            args = tuple(regs[x] if isinstance(x, int) else x for x in operands)
            calls.append((f, args, regs[r]))
        if len(bound) >= 2:
            bound.pop(next(iter(bound)))  # the oldest length
        bound[n] = (regs, calls)
        return regs, calls

    def run(self, inputs: F64, out: F64) -> None:
        """Replay on ``inputs`` (n_inputs, n) into ``out`` (n_outputs, n)."""
        n = inputs.shape[1]
        regs, calls = self._bind(n)
        for i in range(self.n_inputs):
            regs[i][...] = inputs[i]
        for f, args, dest in calls:
            f(*args, out=dest)
        for k, o in enumerate(self._outputs):
            out[k] = regs[o] if isinstance(o, int) else o
