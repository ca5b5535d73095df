"""Linear solvers behind one interface: dense LU and sparse direct (KLU), differentiable, jit- and vmap-safe.

``pattern, slots = SparsityPattern.from_entries(rows, cols, n)`` is built once per model; then
``state = solver.init(pattern)`` and ``x = solver.solve(state, values, rhs)`` (or ``solve_transpose``) for any
number of value sets. Every solver differentiates in ``values`` and ``rhs`` (reverse and forward mode, through
``jax.lax.custom_linear_solve``: a gradient is the solve plus one transposed solve), works under ``jit``,
``vmap`` (values, rhs or both), ``lax.while_loop``/``scan`` and ``jax.checkpoint``, and returns NaN where the
matrix is singular, so that callers test ``~jnp.isfinite(x).all()``.

- :class:`Dense`: scatter to ``(n, n)`` and LAPACK LU. float32 and float64.
- :class:`SparseDirect`: SuiteSparse KLU (the library klujax 0.5.3 ships, called directly), with one symbolic
  analysis per pattern and the last factorization's pivot order reused by every solve.
- :class:`AutoSolver` (:func:`default_solver`): Dense up to ``n = 120``, SparseDirect above.

**Direct KLU calls** (this version). SparseDirect calls KLU's ``klu_analyze`` (once per pattern),
``klu_refactor`` (numeric factorization with the pivot order of the last one; a fresh ``klu_factor`` when
``klu_refactor`` fails, when the pivot ratio ``min|U_kk| / max|U_kk|`` falls 1000x below the fresh
factorization's, or when the residual check below fails) and ``klu_solve`` / ``klu_tsolve`` through ``ctypes``
from a ``jax.pure_callback`` (``vmap``: sequential over the batch), on CSC arrays made once per pattern. The
diagonal shift, the residual check and the refinement run in the callback (NumPy, ``scipy.sparse`` products), so
refinement is one more triangular solve, not a second factorization. Measured inside the compiled Newton loop of
``benchmarks/statics_scaling.py`` at 1e5 elements (600,000 dofs, 11.4 M stored entries; 2 cores shared with
other jobs, ``jax.profiler`` traces, 2026-12-13): the klujax FFI call took 0.63 s per solve plus 0.065 s for the
residual check in XLA; the callback takes 0.36-0.44 s, of which ``klu_refactor`` 0.21-0.25 s, the residual
product 0.033 s. klujax's Python module is no longer imported (its process-wide switches of ``jax_enable_x64``
and the default platform do not happen); its extension module is only loaded for the KLU symbols it exports.
The table below was measured with the previous implementation (the klujax FFI primitive per solve) and is kept
for the comparison of the candidates.

**Measured choice** (``benchmarks/linear_solvers.py --methods all --reps 7``; AMD EPYC, 2 vCPU,
``OPENBLAS_NUM_THREADS=1``, float64, CPU, jit with the index arrays as arguments; medians of 7 calls, methods timed
in interleaved rounds; 2026-12-13). Beam-chain tangent: 6 dofs per node, 12x12 element blocks, non-symmetric
(the SPD matrix of the same pattern gives the same times within noise). ``solve`` is one jitted call (it includes
JAX's dispatch), ``loop`` is the time per solve inside one compiled ``fori_loop`` (a Newton iteration), ``grad`` is
``jax.grad`` of ``w . x`` in values and rhs, ``V4``/``B8`` are vmap over 4 value sets / 8 right-hand sides,
``compile`` is lowering + compilation of the solve / of the grad (separate from the runs). Times in ms.

==================================================  ======  =====  =====  =====  =====  ===========
n = 600 / 6000 / 60000 dofs                          solve   loop   grad     V4     B8   compile, s
==================================================  ======  =====  =====  =====  =====  ===========
SparseDirect (shift + refinement + check, default)    1.08   0.90   1.86    3.0    1.2   0.25 / 0.43
                                                      8.91   8.81   17.1     28     12   0.11 / 0.20
                                                       102    104    202    372    136   0.12 / 0.41
SparseDirect(refine=False)                            0.62   0.53   1.07    1.7    0.8   0.22 / 0.33
                                                      5.05   4.85   9.51     15    6.6
                                                      53.0   55.8    112    204     79
klujax ``solve_with_symbol_f64`` primitive, raw       0.46   0.40   0.89    1.3    0.5   0.02 / 0.06
(symbolic reuse, no shift, no check)                  4.25   4.16   8.20     13    4.5
                                                      50.8   49.4   98.4    169     57
klujax.solve + own custom_vjp (analysis every call)   0.78   0.57   1.32    1.5    0.7   0.02 / 0.06
                                                      5.92   5.73   11.6     15    6.4
                                                      66.8   68.2    137    193     75
klujax.solve with the library's AD                    0.63   0.57   1.72    1.5    0.7
                                                      5.79   5.84   16.3     15    6.2
                                                      67.4   67.9    198    180     73
klujax.solve_with_symbol, public (lexsorts)           2.87   0.84   3.20    3.8    2.9   0.11 / 0.15
                                                      33.4   9.83   38.4     45     35
                                                       429    126    478    569    445
scipy splu + pure_callback + custom_vjp               2.30   1.73   3.65    7.0     14   0.02 / 0.05
                                                      13.5   12.5   27.1     53    105
                                                       119    124    242    493    979
jax.experimental.sparse.linalg.spsolve                1.35   1.09   6.03     --     --   0.04 / 0.41
(no vmap: "Batching rule for 'spsolve' not            10.7   11.1   62.4     --     --
implemented")                                          107    105    719     --     --
Dense (jnp scatter + LU), n = 600                     10.9   10.5   11.8     50     11   0.59 / 0.77
==================================================  ======  =====  =====  =====  =====  ===========

Dense at n = 6000 takes 9 s a solve. Findings, from the numbers and from klujax's source:

- **The symbolic analysis can be reused, and faster than** ``klujax.solve``: the FFI primitive behind
  ``klujax.solve_with_symbol`` takes 24-41 % less time than ``solve`` (which analyses on every call). Its
  slowness (5-8x) comes only from the Python wrapper, which lexsorts the indices in XLA on every call (2-2.5x
  slower even inside a compiled loop, where the sort is loop-invariant); pre-sorting the pattern does not help,
  the sort runs regardless. The C++
  side converts COO to CSC itself and does not need sorted input. So the previous SparseDirect bound
  ``klujax.solve_with_symbol_f64`` / ``tsolve_with_symbol_f64`` directly (klujax 0.5.x internals, checked at
  import) with the pattern kept in CSC order. The split ``factor`` / ``solve_with_numeric`` / ``free_numeric`` path
  (one factorization for several solves) was rejected: its allocation effect breaks ``jax.checkpoint``
  ("Effects not supported in partial-eval of checkpoint/remat") and adds 0.27 ms of dispatch per jitted call.
- **Singular matrices**: on an exactly zero pivot (a dof without stiffness, an unsupported axis-aligned structure)
  klujax *raises* ``JaxRuntimeError: klu_factor/z_factor failed (singular matrix?)`` at run time, which aborts the
  whole compiled program: a Newton loop, or every member of a vmapped batch. SparseDirect therefore moves each
  diagonal entry one ulp away from zero (zero diagonals to ``eps max|A|``; ``from_entries`` always stores the
  diagonal), after which none of the singular test matrices below raised. That shift is below the LU's own backward
  error but coherent, and on ill-conditioned matrices it costs accuracy; one step of iterative refinement
  against the unshifted matrix (a second factorization: the cost of ``refine=True``) restores it. Relative error of
  a clamped steel cantilever under a transverse tip load, against a 4x-refined splu solution:

  ============================  ==============  ===============  =============  =============
  elements (dofs), cond          unshifted KLU   SparseDirect     refine=False   Dense (LAPACK)
  ============================  ==============  ===============  =============  =============
  100 (600), 2.5e9               3.9e-10         7.9e-10          3.9e-8         1.2e-9
  300 (1800), 7.3e11             6.7e-8          3.1e-9           1.6e-6         8.4e-8
  1000 (6000)                    1.5e-6          6.0e-7           1.9e-4         --
  2000 (12000)                   3.3e-5          5.3e-5           3.0e-3         --
  ============================  ==============  ===============  =============  =============

  Then every solve (primal, tangent and transposed, so gradients too) checks the residual of the unshifted
  system: where ``max|A x - b| / max|b| > singular_rtol`` (default ``1e-3``) the result is NaN. Measured
  relative residuals: regular matrices 1e-12 (cond 1e4) to 1.6e-5 (12000-dof cantilever above); singular ones
  1.0 to 6e2 (SparseDirect) and 4e2 (Dense, where finite). What comes back, with the check off / on:

  - zero row and column, all-zero matrix, free-free chains (rotated or axis-aligned, exact or rounding-level zero
    pivots), rank-one matrix: SparseDirect returns finite garbage (``|x|`` 1e15-1e19 where the regular chain
    gives 1e6; the all-zero matrix gives ``2 b``) / NaN; Dense returns inf/NaN for exactly zero pivots and
    finite garbage for rounding-level ones (``|x|`` 1e20) / NaN. Neither raises.
  - a NaN or inf entry: NaN from both.
  - a *consistent* singular system (``b`` in the range of ``A``, e.g. a zero row with zero load there) may come back
    finite and correct to the residual tolerance (SparseDirect) or NaN (Dense).
  - under vmap only the singular members are NaN.
- Solutions and gradients agree with dense LAPACK to about 1e-13 on regular beam chains (``tests/test_linalg.py``
  asserts 1e-10 and 1e-9).
  With klujax's own AD rule a gradient costs 2.5-3x a solve; through ``custom_linear_solve`` it is a solve plus one
  transposed solve (about 2x), and forward mode works too (it does not with a ``custom_vjp``).
- ``AutoSolver`` threshold, from ``benchmarks/linear_solvers.py --small --reps 15`` (ms per solve inside a
  compiled loop, Dense / SparseDirect): n = 12: 0.034 / 0.043, 60: 0.099 / 0.16, 120: 0.25 / 0.26,
  240: 1.09 / 0.42, 480: 5.7 / 0.73, 960: 39 / 1.4; a single jitted call breaks even at n = 60-120, vmap over
  values at n = 60. Dense up to n = 120. (Beam chains are the sparsest case; denser patterns move it up.)

**klujax** (LGPL-2.0-only; CPU only): only its extension module's file is loaded (``ctypes``), at the first
``SparseDirect.init``; klujax's Python module is not imported. float32 values and rhs are accepted by
SparseDirect, solved in float64 and returned as float32; Dense solves float32 natively. Other dtypes raise
``TypeError``. The KLU data (CSC arrays, symbolic analysis, last numeric factorization: O(nnz of the factors)
memory each) are kept per distinct pattern for the life of the process, keyed by a digest of the index arrays:
compiled programs hold their keys. ``init`` also works inside ``jit`` on a traced pattern (a host callback looks the analysis up).
"""

from __future__ import annotations

import abc
import ctypes
import dataclasses
import hashlib
import importlib.util
import threading
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse
from jaxtyping import Array, Float, Int, PyTree, UInt

__all__ = [
    "AbstractLinearSolver",
    "AutoSolver",
    "Banded",
    "Dense",
    "SparseDirect",
    "SparsityPattern",
    "default_solver",
    "matvec",
    "to_dense",
]

# A solve whose relative residual max|A x - b| / max|b| exceeds this is reported as singular (NaN). LU on a
# regular matrix leaves max|A x - b| ~ eps |A| |x| <= eps cond(A) |b|: measured 1e-12 (cond 1e4) to 1.6e-5 (a
# 12000-dof slender cantilever); singular matrices measured 1.0 to 6e2 (module docstring).
DEFAULT_SINGULAR_RTOL = 1e-3
# Lower-precision solves (float32 Dense) use at least this threshold: eps32 cond(A) reaches 1e-2..1 on ordinary
# beam models (bend_45, 8 elements: cond 1.7e6, relative residual 1.7e-2), singular ones stay >= 1.
LOW_PRECISION_SINGULAR_RTOL = 0.5

_F64_EPS = float(np.finfo(np.float64).eps)


# --------------------------------------------------------------------------------------------------------------
# Sparsity pattern
# --------------------------------------------------------------------------------------------------------------


class SparsityPattern(eqx.Module):
    """Fixed COO pattern of a square ``n x n`` matrix: unique ``(row, col)`` pairs, ``rows, cols: (nnz,)``."""

    rows: Int[Array, " nnz"]
    cols: Int[Array, " nnz"]
    n: int = eqx.field(static=True)

    @property
    def nnz(self) -> int:
        """Number of stored entries."""
        return int(self.rows.shape[0])

    @classmethod
    def from_entries(cls, rows_np: Any, cols_np: Any, n: int) -> tuple[SparsityPattern, np.ndarray]:
        """Unique pattern (CSC order, diagonal always included) and slot map ``(len(rows_np),)`` of repeated entries.

        ``values = jax.ops.segment_sum(entry_values, slot_map, pattern.nnz)`` assembles the matrix. The diagonal
        is added even where no entry hits it (its value is then 0): :class:`SparseDirect` needs it to keep an
        exactly singular matrix from aborting the computation (see the module docstring).
        """
        rows = np.asarray(rows_np)
        cols = np.asarray(cols_np)
        n = int(n)
        if n < 1:
            raise ValueError(f"the matrix size n must be >= 1, got {n}")
        if rows.ndim != 1 or cols.ndim != 1 or rows.shape != cols.shape:
            raise ValueError(f"rows and cols must be 1-D of one length, got shapes {rows.shape} and {cols.shape}")
        if rows.size and not (np.issubdtype(rows.dtype, np.integer) and np.issubdtype(cols.dtype, np.integer)):
            raise TypeError(f"rows and cols must be integer arrays, got {rows.dtype} and {cols.dtype}")
        rows = rows.astype(np.int64)
        cols = cols.astype(np.int64)
        if rows.size and (rows.min() < 0 or cols.min() < 0 or rows.max() >= n or cols.max() >= n):
            raise ValueError(f"entry indices must lie in [0, {n}); got rows in [{rows.min()}, {rows.max()}], "
                             f"cols in [{cols.min()}, {cols.max()}]")
        diag = np.arange(n, dtype=np.int64)
        # column-major key: np.unique sorts it, which is CSC order (KLU's own layout, so its COO->CSC pass streams)
        keys = np.concatenate([cols, diag]) * n + np.concatenate([rows, diag])
        unique, inverse = np.unique(keys, return_inverse=True)
        if unique.size >= 2**31:
            raise ValueError(f"{unique.size} stored entries: KLU indexes with int32, at most 2**31 - 1")
        pattern = cls(
            rows=jnp.asarray((unique % n).astype(np.int32)),
            cols=jnp.asarray((unique // n).astype(np.int32)),
            n=n,
        )
        return pattern, inverse[: rows.size].astype(np.int32)


def to_dense(pattern: SparsityPattern, values: Float[Array, " nnz"]) -> Float[Array, "n n"]:
    """Scatter ``values (nnz,)`` into a dense ``(n, n)`` matrix.

    With a concrete pattern (the usual case: ``Model.dofs.pattern()`` is concrete even under ``jit``) this is one
    gather from ``values`` and an appended zero through a static ``(n, n)`` slot table: no scatter, which under
    ``vmap`` XLA:CPU runs with the batch as the minor axis and then transposes (``jax.profiler`` trace of a batch of
    1000 ``bend_45`` solves, 48 dofs: zero fill, scatter and transposing copy took 1.1 s of the 9.1 s run)."""
    return _to_dense(pattern, values)


def _to_dense(pattern: SparsityPattern, values: Array, transpose: bool = False) -> Array:
    """:func:`to_dense` of ``A`` or of ``A^T``."""
    n = pattern.n
    table = _dense_table(pattern)
    if table is None:
        rows, cols = (pattern.cols, pattern.rows) if transpose else (pattern.rows, pattern.cols)
        return jnp.zeros((n, n), values.dtype).at[rows, cols].add(values)
    padded = jnp.concatenate([values, jnp.zeros((1,), values.dtype)])
    return padded[table.T if transpose else table]


def _dense_table(pattern: SparsityPattern) -> np.ndarray | None:
    """``(n, n)`` slot of every entry of the dense matrix (``nnz`` where the pattern has none), or None when the
    pattern is traced or holds repeated entries (then :func:`to_dense` adds them up with a scatter)."""
    if _is_tracer(pattern.rows) or _is_tracer(pattern.cols):
        return None
    rows, cols = np.asarray(pattern.rows), np.asarray(pattern.cols)
    n, nnz = pattern.n, rows.shape[0]
    table = np.full((n, n), nnz, dtype=np.int64)
    table[rows, cols] = np.arange(nnz)
    if np.count_nonzero(table < nnz) != nnz:
        return None
    return table


def matvec(pattern: SparsityPattern, values: Float[Array, " nnz"], x: Float[Array, " n"]) -> Float[Array, " n"]:
    """Sparse product ``A x`` with ``A`` given by ``pattern`` and ``values (nnz,)``; ``x: (n,)``."""
    return _coo_matvec(pattern.rows, pattern.cols, values, x, pattern.n)


def _coo_matvec(rows: Array, cols: Array, values: Array, x: Array, n: int) -> Array:
    return jax.ops.segment_sum(values * x[cols], rows, num_segments=n)


# --------------------------------------------------------------------------------------------------------------
# Interface
# --------------------------------------------------------------------------------------------------------------


class AbstractLinearSolver(eqx.Module):
    """Interface: ``init(pattern) -> state`` once, then ``solve(state, values (nnz,), rhs (n,)) -> x (n,)``.

    ``solve`` and ``solve_transpose`` are differentiable in ``values`` and ``rhs`` (forward and reverse mode), and
    work under ``jit`` and ``vmap`` (over values, rhs or both). A singular matrix gives a non-finite ``x``.
    """

    @abc.abstractmethod
    def init(self, pattern: SparsityPattern) -> PyTree:
        """Symbolic work for ``pattern`` (done once; may be called inside ``jit``)."""
        raise NotImplementedError

    @abc.abstractmethod
    def solve(self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
        """Solve ``A x = rhs`` for ``x (n,)``, ``A`` given by the pattern of ``state`` and ``values (nnz,)``."""
        raise NotImplementedError

    @abc.abstractmethod
    def solve_transpose(
        self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]
    ) -> Float[Array, " n"]:
        """Solve ``A^T x = rhs`` for ``x (n,)``."""
        raise NotImplementedError

    def for_newton(self) -> AbstractLinearSolver:
        """The solver to use for Newton corrections (same ``init`` state): the next iteration corrects a step's
        solve error, so a cheaper, less accurate variant may be returned. This one: itself."""
        return self


class _OneSolveLinearSolver(AbstractLinearSolver):
    """``solve`` and ``solve_transpose`` from one ``_solve(state, values, rhs, transpose)``."""

    def solve(self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
        return self._solve(state, values, rhs, transpose=False)

    def solve_transpose(
        self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]
    ) -> Float[Array, " n"]:
        return self._solve(state, values, rhs, transpose=True)

    @abc.abstractmethod
    def _solve(self, state: Any, values: Array, rhs: Array, transpose: bool) -> Array:
        raise NotImplementedError


def _check_inputs(solver: str, pattern: SparsityPattern, values: Array, rhs: Array, dtypes: tuple) -> None:
    if values.shape != (pattern.nnz,):
        raise ValueError(f"{solver}: values must have shape (nnz,) = ({pattern.nnz},), got {values.shape}")
    if rhs.shape != (pattern.n,):
        raise ValueError(f"{solver}: rhs must have shape (n,) = ({pattern.n},), got {rhs.shape}")
    if values.dtype != rhs.dtype:
        raise TypeError(f"{solver}: values ({values.dtype}) and rhs ({rhs.dtype}) must have the same dtype")
    if values.dtype not in dtypes:
        names = ", ".join(str(np.dtype(d)) for d in dtypes)
        raise TypeError(f"{solver}: supports {names} only, got {values.dtype}")


def _flag_singular(x: Array, residual: Array, b: Array, rtol: float | None, axis: int) -> Array:
    """``x`` with NaN in every column whose relative residual ``max|r| / max|b|`` exceeds ``rtol``."""
    if rtol is None:
        return x
    if jnp.finfo(x.dtype).eps > _F64_EPS:
        rtol = max(rtol, LOW_PRECISION_SINGULAR_RTOL)
    res = jnp.max(jnp.abs(residual), axis=axis, keepdims=True)
    scale = jnp.max(jnp.abs(b), axis=axis, keepdims=True)
    ok = res <= rtol * scale  # NaN residual -> False; b = 0 -> only an exact x = 0 passes
    return jnp.where(ok, x, jnp.full_like(x, jnp.nan))


@jax.custom_jvp
def _cholesky_inverse(K: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """``L^-1`` for ``K = L L^T`` (symmetric positive definite ``K``; NaN where it is not), with a derivative made of
    matrix products only.

    Why not ``cholesky`` and ``solve_triangular`` as they are: their derivatives run more LAPACK calls (triangular
    solves) beside the primal ones, and under ``vmap`` jaxlib 0.10.2 runs each batched LAPACK call as tasks on the
    intra-op pool and waits for them: two at a time on a 2-thread pool deadlock (see :mod:`corojax.batch`). With
    this function and ``eigh`` (whose derivative is also products) every derivative of
    :func:`corojax.linear_buckling` and :func:`corojax.modes` leaves their three LAPACK calls (Cholesky, one triangular
    solve, the eigensolver) one after the other."""
    L = jnp.linalg.cholesky(K)
    return jax.scipy.linalg.solve_triangular(L, jnp.eye(K.shape[0], dtype=K.dtype), lower=True)


@_cholesky_inverse.defjvp
def _cholesky_inverse_jvp(primals, tangents):
    # K = L L^T: L^-1 dK L^-T = X + X^T with X = L^-1 dL lower triangular, so X = Phi(L^-1 dK L^-T) (the lower
    # triangle, half the diagonal) and d(L^-1) = -L^-1 dL L^-1 = -X L^-1
    (K,), (dK,) = primals, tangents
    inv = _cholesky_inverse(K)
    S = inv @ dK @ inv.T
    X = jnp.tril(S, -1) + 0.5 * jnp.diag(jnp.diag(S))
    return inv, -X @ inv


# --------------------------------------------------------------------------------------------------------------
# Dense
# --------------------------------------------------------------------------------------------------------------


class Dense(_OneSolveLinearSolver):
    """Scatter to a dense matrix and LU-factor it (LAPACK ``getrf``); float32 and float64.

    **Fields:**
    - ``singular_rtol``: a solve with ``max|A x - b| / max|b|`` above it returns NaN (``None``: no check).
    """

    singular_rtol: float | None = eqx.field(static=True, default=DEFAULT_SINGULAR_RTOL)

    def init(self, pattern: SparsityPattern) -> SparsityPattern:
        return pattern

    def _solve(self, pattern: Any, values: Array, rhs: Array, transpose: bool) -> Array:
        if not isinstance(pattern, SparsityPattern):
            raise TypeError(f"Dense.solve needs the state returned by Dense.init, got {type(pattern).__name__}")
        _check_inputs("Dense", pattern, values, rhs, (jnp.float32, jnp.float64))
        # gathered as A^T in row-major order, which is A in the column-major order LAPACK factors: no copy
        a_t = _to_dense(pattern, values, transpose=True)
        a = a_t if transpose else a_t.T
        a0 = jax.lax.stop_gradient(a)  # the factorization is never differentiated: custom_linear_solve owns AD
        lu_piv = jax.scipy.linalg.lu_factor(a0)
        rtol = self.singular_rtol

        def solve(_, b):
            x = jax.scipy.linalg.lu_solve(lu_piv, b, trans=0)
            return _flag_singular(x, a0 @ x - b, b, rtol, axis=0)

        def transpose_solve(_, b):
            x = jax.scipy.linalg.lu_solve(lu_piv, b, trans=1)
            return _flag_singular(x, a0.T @ x - b, b, rtol, axis=0)

        return jax.lax.custom_linear_solve(lambda x: a @ x, rhs, solve, transpose_solve)


# --------------------------------------------------------------------------------------------------------------
# Banded
# --------------------------------------------------------------------------------------------------------------


class _BandedState(eqx.Module):
    """Pattern plus its lower and upper bandwidths (``A[i, j] = 0`` unless ``-lower <= j - i <= upper``)."""

    pattern: SparsityPattern
    lower: int = eqx.field(static=True)
    upper: int = eqx.field(static=True)


def _band_table(pattern: SparsityPattern, p: int, q: int) -> np.ndarray | None:
    """``(n, p + q + 1)`` slot of ``A[i, i + j - p]`` for every band position ``(i, j)`` (``nnz`` where the pattern has
    none), or None when the pattern is traced. ``ValueError`` when an entry lies outside the band."""
    if _is_tracer(pattern.rows) or _is_tracer(pattern.cols):
        return None
    rows, cols = np.asarray(pattern.rows, np.int64), np.asarray(pattern.cols, np.int64)
    offset = cols - rows
    if rows.size and (offset.min() < -p or offset.max() > q):
        raise ValueError(
            f"Banded: the pattern has entries outside the band (lower {p}, upper {q}) of the state it was given; "
            "make the state with Banded().init of this pattern"
        )
    table = np.full((pattern.n, p + q + 1), rows.shape[0], dtype=np.int64)
    table[rows, offset + p] = np.arange(rows.shape[0])
    return table


def _band(state: _BandedState, values: Array) -> Array:
    """Band rows ``(n, p + q + 1)`` of ``A``: ``band[i, j] = A[i, i + j - p]`` (zero outside the matrix)."""
    p, q, pat = state.lower, state.upper, state.pattern
    table = _band_table(pat, p, q)
    if table is None:
        return jnp.zeros((pat.n, p + q + 1), values.dtype).at[pat.rows, pat.cols - pat.rows + p].add(values)
    return jnp.concatenate([values, jnp.zeros((1,), values.dtype)])[table]


def _grid(rows: int, cols: int) -> tuple[Array, Array]:
    """Row and column numbers ``(rows, cols)`` (int32) of a grid, from ``lax.broadcasted_iota``: index arrays computed
    in the program, not captured as constants (the band kernels run inside ``custom_vmap`` functions, whose
    constants JAX cannot batch under a batched ``lax.cond``, e.g. the Newton corrections of a batch)."""
    shape = (rows, cols)
    return jax.lax.broadcasted_iota(jnp.int32, shape, 0), jax.lax.broadcasted_iota(jnp.int32, shape, 1)


def _band_gather(band: Array, rows: Array, cols: Array) -> Array:
    """``band[rows, cols]`` (trailing batch axes of ``band`` kept), with rows outside ``0..n-1`` (beyond the matrix)
    read as zero."""
    n = band.shape[0]
    padded = jnp.concatenate([band, jnp.zeros((1, *band.shape[1:]), band.dtype)])
    return padded[jnp.where((rows >= 0) & (rows < n), rows, n), cols]


def _band_transpose(band: Array, p: int, q: int) -> Array:
    """Band rows of ``A^T`` (lower bandwidth ``q``, upper ``p``) from those of ``A`` (trailing batch axes kept)."""
    c, t = _grid(band.shape[0], p + q + 1)
    return _band_gather(band, c + t - q, p + q - t)  # A^T[c, c + t - q] = A[c + t - q, c] = band[c + t - q, p + q - t]


def _band_matvec(band: Array, p: int, x: Array) -> Array:
    """``A x`` from the band rows of ``A`` (one static gather of ``x``, no scatter; trailing batch axes of ``band``
    and ``x`` kept)."""
    n, w = band.shape[:2]
    tail = x.shape[1:]
    x_pad = jnp.concatenate([jnp.zeros((p, *tail), x.dtype), x, jnp.zeros((w - 1 - p, *tail), x.dtype)])
    i, j = _grid(n, w)
    return jnp.sum(band * x_pad[i + j], axis=1)


# The band kernels below take arrays with any number of trailing batch axes (the unbatched call has none). Under
# vmap they are called once for the whole batch with the batch moved last (jax.custom_batching.custom_vmap): every
# step of their scans then works on contiguous vectors of batch entries, where vmap's own rule would put the batch
# first and leave each step small strided (12 x 12) pieces (measured, 1000 bend_45 tangents of 48 dofs: see Banded).


def _batch_last(fn):
    """``fn`` (whose arguments and results are arrays with trailing batch axes) with a vmap rule that moves the
    mapped axis of every argument last (broadcasting unmapped ones) and the results' back to the front."""
    wrapped = jax.custom_batching.custom_vmap(fn)

    @wrapped.def_vmap
    def rule(axis_size, in_batched, *args):
        moved = [jnp.moveaxis(a, 0, -1) if batched else jnp.broadcast_to(a[..., None], (*a.shape, axis_size))
                 for a, batched in zip(args, in_batched)]
        out = wrapped(*moved)
        return jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), out), jax.tree.map(lambda _: True, out)

    return wrapped


def _band_lu_scan(window: Array, new_col: Array, new_row: Array, unroll: int) -> tuple[Array, Array]:
    """The pivot loop of :func:`_band_lu` (no constants inside: under a batched ``lax.cond`` JAX batches the
    constants of a ``custom_vmap`` function, which it does not allow)."""

    def step(w, xs):
        col, row = xs
        u = w[0]
        l = w[1:, 0] / u[0][None]
        schur = w[1:, 1:] - l[:, None] * u[None, 1:]
        w = jnp.concatenate([jnp.concatenate([schur, col[:, None]], axis=1), row[None, :]], axis=0)
        return w, (u, l)

    _, (u_rows, l_cols) = jax.lax.scan(step, window, (new_col, new_row), unroll=unroll)
    return u_rows, l_cols


def _band_lu(band: Array, p: int, q: int, unroll: int) -> tuple[Array, Array]:
    """LU without pivoting in the band: ``U_rows (n, q + 1)`` with ``U[k, k + t] = U_rows[k, t]`` and ``L_cols (n, p)``
    with ``L[k + 1 + s, k] = L_cols[k, s]`` (unit diagonal).

    A ``lax.scan`` over the ``n`` pivots whose carry is the active ``(p + 1, q + 1)`` window of the Schur
    complement (rows ``k..k+p``, columns ``k..k+q``): each step takes the pivot row and the multipliers, applies the
    rank-one update, and appends the column ``k + q + 1`` and the row ``k + p + 1`` of ``A``, which no earlier step
    has touched. ``O(n p q)`` work in ``n`` steps of fixed shapes."""
    n = band.shape[0]
    r0, c0 = _grid(p + 1, q + 1)
    window = _band_gather(band, r0, c0 - r0 + p)  # A[r, c], r <= p, c <= q
    k, s = _grid(n, p)
    new_col = _band_gather(band, k + 1 + s, q + p - s)  # A[k+1+s, k+q+1]
    k, t = _grid(n, q + 1)
    new_row = _band_gather(band, k + p + 1, t)  # A[k+p+1, k+t]
    return _batch_last(lambda w, c, r: _band_lu_scan(w, c, r, unroll))(window, new_col, new_row)


def _band_forward(coef: Array, diag: Array | None, b: Array, unroll: int) -> Array:
    """Solve ``T y = b``, ``T`` lower triangular with ``T[k + 1 + s, k] = coef[k, s]`` and diagonal ``diag`` (ones if
    None); column-oriented, the carry the next ``m`` entries of the updated right-hand side."""
    n, m = coef.shape[:2]
    d = jnp.ones_like(b) if diag is None else diag
    if m == 0:
        return b / d
    b_pad = jnp.concatenate([b, jnp.zeros((m, *b.shape[1:]), b.dtype)])

    def step(c, xs):
        cf, b_next, dk = xs
        yk = c[0] / dk
        return jnp.concatenate([c[1:], b_next[None]]) - cf * yk[None], yk

    _, y = jax.lax.scan(step, b_pad[:m], (coef, b_pad[m:], d), unroll=unroll)
    return y


def _band_backward(coef: Array, diag: Array | None, y: Array, unroll: int) -> Array:
    """Solve ``T x = y``, ``T`` upper triangular with ``T[k, k + 1 + s] = coef[k, s]`` and diagonal ``diag`` (ones if
    None); row-oriented from the last row, the carry ``x[k+1 .. k+m]``."""
    n, m = coef.shape[:2]
    d = jnp.ones_like(y) if diag is None else diag
    if m == 0:
        return y / d

    def step(c, xs):
        cf, yk, dk = xs
        xk = (yk - jnp.sum(cf * c, axis=0)) / dk
        return jnp.concatenate([xk[None], c[:-1]]), xk

    _, x = jax.lax.scan(step, jnp.zeros((m, *y.shape[1:]), y.dtype), (coef, y, d), reverse=True, unroll=unroll)
    return x


def _band_solve_checked(band: Array, b: Array, p: int, q: int, transpose: bool, unroll: int) -> tuple[Array, Array]:
    """``x = A^-1 b`` (``A^-T b`` if ``transpose``) and the residual of that solve, from the band rows of ``A``
    (trailing batch axes): LU, the triangular solves and the check's product in one function, so that under
    ``vmap`` (:func:`_batch_last`) the batch is moved last once, on the band and ``b``, not on each of the LU's
    inputs and factors (1,000 ``bend_45`` solves: 0.80-0.84 s against 0.82-1.19 s, README's batch section)."""
    u_rows, l_cols = _band_lu(band, p, q, unroll)
    x = _band_lu_solve(u_rows, l_cols, b, transpose, unroll)
    product = _band_matvec(_band_transpose(band, p, q), q, x) if transpose else _band_matvec(band, p, x)
    return x, product - b


def _band_lu_solve(u_rows: Array, l_cols: Array, b: Array, transpose: bool, unroll: int) -> Array:
    """``A^-1 b`` (``A^-T b`` if ``transpose``) from :func:`_band_lu`'s factors."""

    def impl(u, l, rhs):
        if transpose:  # A^T x = b: U^T z = b, L^T x = z
            return _band_backward(l, None, _band_forward(u[:, 1:], u[:, 0], rhs, unroll), unroll)
        return _band_backward(u[:, 1:], u[:, 0], _band_forward(l, None, rhs, unroll), unroll)  # L y = b, U x = y

    return _batch_last(impl)(u_rows, l_cols, b)


class Banded(_OneSolveLinearSolver):
    """LU factorization in the band of the pattern, **without pivoting**, as ``lax.scan`` loops of fixed shapes:
    for chain-like patterns (a beam chain numbered along it: half-bandwidth 11 for 6-dof nodes), batched cheaply
    under ``vmap`` (every operation vectorizes over the batch, where :class:`Dense` runs one LAPACK ``getrf`` per
    item). float32 and float64.

    ``init`` finds the lower and upper bandwidths ``p``, ``q`` of the pattern (it must be concrete: they fix array
    shapes) and raises ``ValueError`` when the pattern is not banded: ``2 max(p, q) >= n`` (the band then holds the
    corners of the matrix; use :class:`Dense` or :class:`SparseDirect`). Each solve factors (``~2 n p q`` flops, ``n``
    scan steps) and substitutes (``2 n (p + q)`` flops, ``2 n`` steps); under ``vmap`` the batch is moved to the last
    axis once, on the band rows and the right-hand side, so that every scan step works on contiguous vectors of batch
    entries. The result is exact (to rounding) for any matrix whose entries lie in the band; the band structure is
    not assumed beyond the pattern's entries.

    **No pivoting.** Diagonal pivots are used as they come, which is stable for diagonally dominant and symmetric
    positive definite matrices and, in practice, for the near-symmetric tangents of stable structures. A zero
    pivot (a singular matrix, or a regular one that needs row exchanges, e.g. a zero diagonal entry) gives
    inf/NaN; a tiny one gives a large residual. Both are caught by the residual check that :class:`Dense` also
    does (``max|A x - b| / max|b| > singular_rtol``: the result is NaN), so a solve returns either a solution to
    that residual or NaN, never silent garbage; with ``singular_rtol=None`` nothing is checked.

    **Fields:**
    - ``singular_rtol``: a solve with ``max|A x - b| / max|b|`` above it returns NaN (``None``: no check).
    - ``unroll``: the ``unroll`` of the ``lax.scan`` loops (steps per loop iteration; more is faster for small ``n``
      and compiles longer).
    """

    singular_rtol: float | None = eqx.field(static=True, default=DEFAULT_SINGULAR_RTOL)
    unroll: int = eqx.field(static=True, default=4)

    def init(self, pattern: SparsityPattern) -> _BandedState:
        if _is_tracer(pattern.rows) or _is_tracer(pattern.cols):
            raise ValueError(
                "Banded.init needs a concrete pattern (its bandwidths fix array shapes); call init outside jit, or "
                "on Model.dofs.pattern(), which is concrete under jit"
            )
        rows, cols = np.asarray(pattern.rows, np.int64), np.asarray(pattern.cols, np.int64)
        p = int(max(0, (rows - cols).max(initial=0)))
        q = int(max(0, (cols - rows).max(initial=0)))
        n = pattern.n
        if max(p, q) > 0 and 2 * max(p, q) >= n:
            raise ValueError(
                f"Banded: the pattern is not banded: lower bandwidth {p}, upper {q} for n = {n} (needs "
                f"2 max(lower, upper) < n); use Dense or SparseDirect, or number the dofs along the chain"
            )
        return _BandedState(pattern=pattern, lower=p, upper=q)

    def _solve(self, state: Any, values: Array, rhs: Array, transpose: bool) -> Array:
        if not isinstance(state, _BandedState):
            raise TypeError(f"Banded.solve needs the state returned by Banded.init, got {type(state).__name__}")
        pat, p, q = state.pattern, state.lower, state.upper
        _check_inputs("Banded", pat, values, rhs, (jnp.float32, jnp.float64))
        unroll, rtol = self.unroll, self.singular_rtol
        if not (_is_tracer(pat.rows) or _is_tracer(pat.cols)):
            # concrete pattern (the usual case): LU, solve and check in one batch-last function
            band = _band(state, values)
            band0 = jax.lax.stop_gradient(band)  # never differentiated: custom_linear_solve owns the derivatives
            band_t = _band_transpose(band, p, q) if transpose else None

            def solve_checked(b, t):
                x, residual = _batch_last(lambda a, r: _band_solve_checked(a, r, p, q, t, unroll))(band0, b)
                return _flag_singular(x, residual, b, rtol, axis=0)

            def mv(x):  # the product with the matrix being solved, for custom_linear_solve's derivatives
                return _band_matvec(band_t, q, x) if transpose else _band_matvec(band, p, x)

            return jax.lax.custom_linear_solve(
                mv, rhs, lambda _, b: solve_checked(b, transpose), lambda _, b: solve_checked(b, not transpose)
            )
        # traced pattern: the band by a scatter, products straight from the entries (a traced entry outside the band
        # would be dropped from the band, and the residual check then flags the solve)
        v0 = jax.lax.stop_gradient(values)
        u_rows, l_cols = _band_lu(_band(state, v0), p, q, unroll)
        rows, cols = (pat.cols, pat.rows) if transpose else (pat.rows, pat.cols)
        mv = lambda x: _coo_matvec(rows, cols, values, x, pat.n)  # noqa: E731
        mv0 = lambda x: _coo_matvec(rows, cols, v0, x, pat.n)  # noqa: E731
        mv0_t = lambda x: _coo_matvec(cols, rows, v0, x, pat.n)  # noqa: E731
        # mv0 is the product with the matrix being solved (A, or A^T for solve_transpose), mv0_t with its transpose

        def forward_solve(_, b):
            x = _band_lu_solve(u_rows, l_cols, b, transpose, unroll)
            return _flag_singular(x, mv0(x) - b, b, rtol, axis=0)

        def transpose_solve(_, b):
            x = _band_lu_solve(u_rows, l_cols, b, not transpose, unroll)
            return _flag_singular(x, mv0_t(x) - b, b, rtol, axis=0)

        return jax.lax.custom_linear_solve(mv, rhs, forward_solve, transpose_solve)


# --------------------------------------------------------------------------------------------------------------
# Sparse direct (KLU, called directly from a host callback)
# --------------------------------------------------------------------------------------------------------------

_KLU: Any = None
_KLU_LOCK = threading.Lock()


def _klu_library() -> Any:
    """SuiteSparse KLU (int32 interface) from the extension module klujax ships, loaded with ctypes.

    The module itself is not imported (so klujax's process-wide switches of ``jax_enable_x64`` and the default
    platform never happen); KLU is linked into it statically and its ``klu_*`` symbols are exported.
    """
    global _KLU
    if _KLU is None:
        with _KLU_LOCK:
            if _KLU is None:
                spec = importlib.util.find_spec("klujax_cpp")
                if spec is None or spec.origin is None:
                    raise ImportError("corojax.linalg.SparseDirect needs klujax (pip install klujax==0.5.3)")
                lib = ctypes.CDLL(spec.origin)
                p, i32 = ctypes.c_void_p, ctypes.c_int32
                for name, res, args in (
                    ("klu_defaults", ctypes.c_int, [p]),
                    ("klu_analyze", p, [i32, p, p, p]),
                    ("klu_factor", p, [p, p, p, p, p]),
                    ("klu_refactor", ctypes.c_int, [p, p, p, p, p, p]),
                    ("klu_solve", ctypes.c_int, [p, p, i32, i32, p, p]),
                    ("klu_tsolve", ctypes.c_int, [p, p, i32, i32, p, p]),
                    ("klu_rcond", ctypes.c_int, [p, p, p]),
                    ("klu_free_numeric", ctypes.c_int, [p, p]),
                ):
                    fn = getattr(lib, name)
                    fn.restype, fn.argtypes = res, args
                version = (ctypes.c_int * 3)()
                lib.klu_version(version)
                if tuple(version)[:1] != (2,):
                    raise ImportError(f"corojax.linalg.SparseDirect needs KLU 2.x, found {tuple(version)}")
                _KLU = lib
    return _KLU


class _KLUCommon(ctypes.Structure):
    """The leading fields of KLU 2.x's ``klu_common`` (its full size is reserved by ``_reserve``)."""

    _fields_ = [
        ("tol", ctypes.c_double), ("memgrow", ctypes.c_double), ("initmem_amd", ctypes.c_double),
        ("initmem", ctypes.c_double), ("maxwork", ctypes.c_double), ("btf", ctypes.c_int),
        ("ordering", ctypes.c_int), ("scale", ctypes.c_int), ("user_order", ctypes.c_void_p),
        ("user_data", ctypes.c_void_p), ("halt_if_singular", ctypes.c_int), ("status", ctypes.c_int),
        ("nrealloc", ctypes.c_int), ("structural_rank", ctypes.c_int32), ("numerical_rank", ctypes.c_int32),
        ("singular_col", ctypes.c_int32), ("noffdiag", ctypes.c_int32), ("flops", ctypes.c_double),
        ("rcond", ctypes.c_double), ("condest", ctypes.c_double), ("rgrowth", ctypes.c_double),
        ("work", ctypes.c_double), ("memusage", ctypes.c_size_t), ("mempeak", ctypes.c_size_t),
        ("_reserve", ctypes.c_char * 256),
    ]


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


class _KLUNumeric:
    """A numeric factorization slot: KLU's ``klu_common`` and the last factorization (NULL until the first)."""

    def __init__(self, lib):
        self.common = _KLUCommon()
        lib.klu_defaults(ctypes.byref(self.common))
        self.numeric = ctypes.c_void_p()
        self.rcond_fresh = 0.0


class _KLUFactors:
    """KLU data of one pattern, alive for the life of the process: CSC arrays, the symbolic analysis (read-only
    once made), and a pool of numeric factorizations, one per solve running at the same time (host callbacks of
    several devices run concurrently); each keeps its last pivot order for ``klu_refactor``."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, n: int):
        lib = _klu_library()
        order = np.lexsort((rows, cols))  # CSC order (identity for SparsityPattern.from_entries)
        self.perm = None if np.array_equal(order, np.arange(order.size)) else order
        r, c = rows[order], cols[order]
        if r.size and np.any((np.diff(c) == 0) & (np.diff(r) == 0)):
            raise ValueError("SparseDirect: the pattern has repeated (row, col) entries")
        self.n = int(n)
        self.indices = np.ascontiguousarray(r, dtype=np.int32)
        self.indptr = np.zeros(self.n + 1, dtype=np.int32)
        np.cumsum(np.bincount(c, minlength=self.n), out=self.indptr[1:])
        self.diag = np.nonzero(r == c)[0]
        common = _KLUCommon()
        lib.klu_defaults(ctypes.byref(common))
        self.symbolic = lib.klu_analyze(self.n, _ptr(self.indptr), _ptr(self.indices), ctypes.byref(common))
        if not self.symbolic:
            raise RuntimeError(f"KLU analysis failed (status {common.status})")
        self._idle: list[_KLUNumeric] = []
        self._pool_lock = threading.Lock()

    def _factor(self, lib, slot: _KLUNumeric, ax: np.ndarray) -> bool:
        """Fresh factorization (new pivot order); False if KLU found the matrix singular."""
        if slot.numeric:
            lib.klu_free_numeric(ctypes.byref(slot.numeric), ctypes.byref(slot.common))
        slot.numeric = ctypes.c_void_p(lib.klu_factor(_ptr(self.indptr), _ptr(self.indices), _ptr(ax),
                                                      self.symbolic, ctypes.byref(slot.common)))
        if not slot.numeric:
            return False
        lib.klu_rcond(self.symbolic, slot.numeric, ctypes.byref(slot.common))
        slot.rcond_fresh = float(slot.common.rcond)
        return True

    def _refactor(self, lib, slot: _KLUNumeric, ax: np.ndarray) -> bool:
        """Numeric refactorization with the slot's last pivot order; False when that order is no longer good for
        these values (KLU fails, or the pivot ratio ``min|U_kk| / max|U_kk|`` fell 1000x below the fresh one's)."""
        if not slot.numeric:
            return False
        if not lib.klu_refactor(_ptr(self.indptr), _ptr(self.indices), _ptr(ax), self.symbolic, slot.numeric,
                                ctypes.byref(slot.common)):
            return False
        lib.klu_rcond(self.symbolic, slot.numeric, ctypes.byref(slot.common))
        rc = float(slot.common.rcond)
        return np.isfinite(rc) and rc >= 1e-3 * slot.rcond_fresh

    def matvec(self, ax: np.ndarray, x: np.ndarray, transpose: bool) -> np.ndarray:
        """``A x`` (``A^T x``) with ``A`` in this CSC layout and values ``ax``."""
        kind = scipy.sparse.csr_array if transpose else scipy.sparse.csc_array
        return kind((ax, self.indices, self.indptr), shape=(self.n, self.n), copy=False) @ x

    def solve(self, values: np.ndarray, b: np.ndarray, transpose: bool, refine: bool, rtol: float | None):
        """Solve in float64 (see :class:`SparseDirect`); NaN where singular."""
        lib = _klu_library()
        with self._pool_lock:
            slot = self._idle.pop() if self._idle else _KLUNumeric(lib)
        try:
            return self._solve(lib, slot, values, b, transpose, refine, rtol)
        finally:
            with self._pool_lock:
                self._idle.append(slot)

    def _solve(self, lib, slot, values, b, transpose, refine, rtol):
        ax = np.ascontiguousarray(values if self.perm is None else values[self.perm], dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        # move every diagonal entry one ulp away from zero (zeros to eps max|A|): see the module docstring
        shifted = ax.copy()
        d = shifted[self.diag]
        zero = d == 0
        away = np.nextafter(d, np.where(d < 0, -np.inf, np.inf))
        if zero.any():
            big = float(np.max(np.abs(ax)))
            away[zero] = _F64_EPS * big if big > 0 else 1.0
        shifted[self.diag] = away
        solve = lib.klu_tsolve if transpose else lib.klu_solve
        common = ctypes.byref(slot.common)
        for attempt in range(2):
            fresh = not (attempt == 0 and self._refactor(lib, slot, shifted))
            if fresh and not self._factor(lib, slot, shifted):
                return np.full(self.n, np.nan)
            x = np.array(b, dtype=np.float64, copy=True)
            solve(self.symbolic, slot.numeric, self.n, 1, _ptr(x), common)
            # unshifted residual, before refinement: r = -(shift) x is of the size of the LU's own rounding
            # residual, so it tells singular from regular as well
            r = self.matvec(ax, x, transpose) - b
            res = float(np.max(np.abs(r))) if r.size else 0.0
            scale = float(np.max(np.abs(b))) if b.size else 0.0
            good = rtol is None or res <= rtol * scale  # NaN residual -> False
            if good or fresh:
                break  # else: the reused pivot order may be what failed; retry with a fresh factorization
        if not good:
            return np.full(self.n, np.nan)
        if refine:
            solve(self.symbolic, slot.numeric, self.n, 1, _ptr(r), common)
            x = x - r
        return x


# One set of KLU data per distinct pattern, alive for the life of the process (compiled programs hold its key).
# Keyed by a 128-bit digest of the index arrays; O(nnz) memory each (the LU factors).
_FACTORS: list[_KLUFactors] = []
_FACTOR_KEYS: dict[tuple, int] = {}
_FACTORS_LOCK = threading.Lock()


def _factors_key(rows: np.ndarray, cols: np.ndarray, n: int) -> np.uint64:
    rows = np.ascontiguousarray(rows, dtype=np.int32)
    cols = np.ascontiguousarray(cols, dtype=np.int32)
    digest = hashlib.blake2b(rows.tobytes(), digest_size=16)
    digest.update(cols.tobytes())
    key = (int(n), int(rows.size), digest.digest())
    with _FACTORS_LOCK:
        index = _FACTOR_KEYS.get(key)
        if index is None:
            _FACTORS.append(_KLUFactors(rows, cols, int(n)))
            index = _FACTOR_KEYS[key] = len(_FACTORS) - 1
    return np.uint64(index)


def _is_tracer(x: Any) -> bool:
    return isinstance(x, jax.core.Tracer)


class _KLUState(eqx.Module):
    """Pattern plus the key (uint64 scalar) of its KLU data in this process."""

    pattern: SparsityPattern
    key: UInt[Array, ""]


def _klu_solve(key, values, b, transpose: bool, refine: bool, rtol: float | None):
    """KLU solve of ``A x = b`` (``A^T x = b`` if ``transpose``), float64 ``values (nnz,)`` and ``b (n,)``."""

    def host(k, v, rhs):
        return _FACTORS[int(k)].solve(np.asarray(v), np.asarray(rhs), transpose, refine, rtol)

    return jax.pure_callback(host, jax.ShapeDtypeStruct(b.shape, jnp.float64), key, values, b,
                             vmap_method="sequential")


class SparseDirect(_OneSolveLinearSolver):
    """Sparse LU (SuiteSparse KLU) reusing one symbolic analysis and pivot order per pattern; CPU, float64 inside.

    float32 values and rhs are solved in float64 and the result cast back to float32. The pattern must hold the
    diagonal (``SparsityPattern.from_entries`` ensures it) for exactly singular matrices to come back as NaN.

    **Fields:**
    - ``singular_rtol``: a solve with ``max|A x - b| / max|b|`` above it returns NaN (``None``: no check).
    - ``refine``: one step of iterative refinement (one more triangular solve and product with ``A``) to undo
      the diagonal shift that keeps exactly singular matrices regular; ``False`` can lose up to ~2 digits on
      ill-conditioned matrices.
    """

    singular_rtol: float | None = eqx.field(static=True, default=DEFAULT_SINGULAR_RTOL)
    refine: bool = eqx.field(static=True, default=True)

    def for_newton(self) -> SparseDirect:
        """Without iterative refinement: Newton's residual test decides convergence, and the next iteration
        corrects the step's error (at most ~2 digits lost on ill-conditioned matrices, module docstring); the
        singularity check is kept."""
        return dataclasses.replace(self, refine=False)

    def init(self, pattern: SparsityPattern) -> _KLUState:
        _klu_library()  # load now, at trace time, never inside the host callback
        n = pattern.n
        if _is_tracer(pattern.rows) or _is_tracer(pattern.cols):
            # pattern only known at run time: look its analysis up (or make it) from a host callback
            key = jax.pure_callback(
                lambda r, c: _factors_key(np.asarray(r), np.asarray(c), n),
                jax.ShapeDtypeStruct((), jnp.uint64),
                pattern.rows,
                pattern.cols,
                vmap_method="sequential",
            )
        else:
            key = jnp.asarray(_factors_key(np.asarray(pattern.rows), np.asarray(pattern.cols), n))
        return _KLUState(pattern=pattern, key=key)

    def _solve(self, state: Any, values: Array, rhs: Array, transpose: bool) -> Array:
        if not isinstance(state, _KLUState):
            raise TypeError(
                f"SparseDirect.solve needs the state returned by SparseDirect.init, got {type(state).__name__}"
            )
        p = state.pattern
        _check_inputs("SparseDirect", p, values, rhs, (jnp.float32, jnp.float64))
        dtype = values.dtype
        n = p.n
        rows, cols = (p.cols, p.rows) if transpose else (p.rows, p.cols)
        v64 = jax.lax.stop_gradient(values).astype(jnp.float64)

        def klu(b, t):
            x = _klu_solve(state.key, v64, b.astype(jnp.float64), t, self.refine, self.singular_rtol)
            return x.astype(dtype)

        return jax.lax.custom_linear_solve(
            lambda x: _coo_matvec(rows, cols, values, x, n),
            rhs,
            lambda _, b: klu(b, transpose),
            lambda _, b: klu(b, not transpose),
        )


# --------------------------------------------------------------------------------------------------------------
# Automatic choice
# --------------------------------------------------------------------------------------------------------------


class AutoSolver(AbstractLinearSolver):
    """:class:`Dense` for ``n <= threshold``, else :class:`SparseDirect`.

    **Fields:**
    - ``threshold``: largest ``n`` solved densely.
    - ``dense``, ``sparse``: the two solvers.
    """

    threshold: int = eqx.field(static=True, default=120)
    dense: Dense = Dense()
    sparse: SparseDirect = SparseDirect()

    def for_newton(self) -> AutoSolver:
        return dataclasses.replace(self, dense=self.dense.for_newton(), sparse=self.sparse.for_newton())

    def _pick(self, n: int) -> AbstractLinearSolver:
        return self.dense if n <= self.threshold else self.sparse

    def init(self, pattern: SparsityPattern) -> PyTree:
        return self._pick(pattern.n).init(pattern)

    def solve(self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
        return self._pick(rhs.shape[0]).solve(state, values, rhs)

    def solve_transpose(
        self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]
    ) -> Float[Array, " n"]:
        return self._pick(rhs.shape[0]).solve_transpose(state, values, rhs)


def default_solver() -> AbstractLinearSolver:
    """The solver used when none is given: :class:`AutoSolver` with its measured threshold."""
    return AutoSolver()
