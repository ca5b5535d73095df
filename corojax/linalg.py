"""Linear solvers behind one interface: dense LU and sparse direct (KLU), differentiable, jit- and vmap-safe.

``pattern, slots = SparsityPattern.from_entries(rows, cols, n)`` is built once per model; then
``state = solver.init(pattern)`` and ``x = solver.solve(state, values, rhs)`` (or ``solve_transpose``) for any
number of value sets. Every solver differentiates in ``values`` and ``rhs`` (reverse and forward mode, through
``jax.lax.custom_linear_solve``: a gradient is the solve plus one transposed solve), works under ``jit``,
``vmap`` (values, rhs or both), ``lax.while_loop``/``scan`` and ``jax.checkpoint``, and returns NaN where the
matrix is singular, so that callers test ``~jnp.isfinite(x).all()``.

- :class:`Dense`: scatter to ``(n, n)`` and LAPACK LU. float32 and float64.
- :class:`SparseDirect`: KLU through klujax 0.5.3, with one symbolic analysis per pattern reused by every solve.
- :class:`AutoSolver` (:func:`default_solver`): Dense up to ``n = 120``, SparseDirect above.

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
  side converts COO to CSC itself and does not need sorted input. So SparseDirect binds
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

**klujax** (LGPL-2.0-only; CPU only) is imported lazily, at the first ``SparseDirect.init``. Importing it sets
``jax_enable_x64=True`` (kept: SparseDirect computes in float64, and ``corojax`` enables x64 anyway) and
``jax_platform_name="cpu"`` for the whole process; the latter is restored right after the import. float32 values
and rhs are accepted by SparseDirect, solved in float64 and returned as float32; Dense solves float32 natively.
Other dtypes raise ``TypeError``. The symbolic analyses (O(n) memory each) are cached per distinct pattern for the
life of the process, keyed by a digest of the index arrays: compiled programs hold their addresses. ``init`` also
works inside ``jit`` on a traced pattern (a host callback looks the analysis up).
"""

from __future__ import annotations

import abc
import dataclasses
import hashlib
import threading
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int, PyTree, UInt

__all__ = [
    "AbstractLinearSolver",
    "AutoSolver",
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
    """Scatter ``values (nnz,)`` into a dense ``(n, n)`` matrix."""
    n = pattern.n
    return jnp.zeros((n, n), values.dtype).at[pattern.rows, pattern.cols].add(values)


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


# --------------------------------------------------------------------------------------------------------------
# Dense
# --------------------------------------------------------------------------------------------------------------


class Dense(AbstractLinearSolver):
    """Scatter to a dense matrix and LU-factor it (LAPACK ``getrf``); float32 and float64.

    **Fields:**
    - ``singular_rtol``: a solve with ``max|A x - b| / max|b|`` above it returns NaN (``None``: no check).
    """

    singular_rtol: float | None = eqx.field(static=True, default=DEFAULT_SINGULAR_RTOL)

    def init(self, pattern: SparsityPattern) -> SparsityPattern:
        return pattern

    def solve(self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
        return self._solve(state, values, rhs, transpose=False)

    def solve_transpose(
        self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]
    ) -> Float[Array, " n"]:
        return self._solve(state, values, rhs, transpose=True)

    def _solve(self, pattern: Any, values: Array, rhs: Array, transpose: bool) -> Array:
        if not isinstance(pattern, SparsityPattern):
            raise TypeError(f"Dense.solve needs the state returned by Dense.init, got {type(pattern).__name__}")
        _check_inputs("Dense", pattern, values, rhs, (jnp.float32, jnp.float64))
        a = to_dense(pattern, values)
        if transpose:
            a = a.T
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
# Sparse direct (KLU through klujax)
# --------------------------------------------------------------------------------------------------------------

_KLUJAX: Any = None
_KLUJAX_LOCK = threading.Lock()


def _klujax() -> Any:
    """Import klujax on first use; undo its switch of the default platform to CPU (x64 stays on)."""
    global _KLUJAX
    if _KLUJAX is None:
        with _KLUJAX_LOCK:
            if _KLUJAX is None:
                read = getattr(jax.config, "_read", None)
                platform = read("jax_platform_name") if read is not None else None
                import klujax  # noqa: PLC0415  (sets jax_enable_x64=True and jax_platform_name="cpu")

                if read is not None and read("jax_platform_name") != platform:
                    jax.config.update("jax_platform_name", platform)
                for name in ("solve_with_symbol_f64", "tsolve_with_symbol_f64", "dot_f64", "analyze"):
                    if not hasattr(klujax, name):
                        raise ImportError(f"corojax.linalg.SparseDirect needs klujax 0.5.x (no klujax.{name})")
                _KLUJAX = klujax
    return _KLUJAX


# One KLU symbolic analysis per distinct pattern, alive for the life of the process (compiled programs hold its
# address). Keyed by a 128-bit digest of the index arrays; O(n) memory each.
_SYMBOLIC: dict[tuple, Any] = {}
_SYMBOLIC_LOCK = threading.Lock()


def _symbolic_address(rows: np.ndarray, cols: np.ndarray, n: int) -> np.uint64:
    rows = np.ascontiguousarray(rows, dtype=np.int32)
    cols = np.ascontiguousarray(cols, dtype=np.int32)
    digest = hashlib.blake2b(rows.tobytes(), digest_size=16)
    digest.update(cols.tobytes())
    key = (int(n), int(rows.size), digest.digest())
    with _SYMBOLIC_LOCK:
        symbolic = _SYMBOLIC.get(key)
        if symbolic is None:
            klujax = _klujax()
            with jax.ensure_compile_time_eval():
                symbolic = klujax.analyze(rows, cols, int(n))
            _SYMBOLIC[key] = symbolic
    return np.uint64(symbolic.raw)


def _is_tracer(x: Any) -> bool:
    return isinstance(x, jax.core.Tracer)


class _KLUState(eqx.Module):
    """Pattern plus the address of its KLU symbolic analysis (uint64 scalar)."""

    pattern: SparsityPattern
    symbolic: UInt[Array, ""]


def _klu_solve(rows, cols, symbolic, values, b, transpose: bool, refine: bool, rtol: float | None):
    """KLU solve of ``A x = b`` (``A^T x = b`` if ``transpose``), float64 ``values (nnz,)`` and ``b (n,)``."""
    klujax = _klujax()
    rows = rows.astype(jnp.int32)  # the FFI takes int32 indices
    cols = cols.astype(jnp.int32)
    # An exactly zero pivot makes klujax raise, which aborts the whole compiled program (a Newton loop, a vmapped
    # batch). Moving every diagonal entry one ulp away from zero (zeros to eps max|A|) prevents that; it is below
    # the backward error of the LU itself, but coherent, so it can cost accuracy on ill-conditioned matrices
    # (module docstring); one step of iterative refinement against the unshifted matrix removes that.
    big = jnp.max(jnp.abs(values))
    floor = jnp.where(big > 0, _F64_EPS * big, jnp.ones_like(big))
    away = jnp.nextafter(values, jnp.where(values < 0, -jnp.inf, jnp.inf))
    shifted = jnp.where(cols == rows, jnp.where(values == 0, floor, away), values)
    prim = klujax.tsolve_with_symbol_f64 if transpose else klujax.solve_with_symbol_f64
    ar, ac = (cols, rows) if transpose else (rows, cols)

    def klu(rhs):  # the primitive itself: the public wrapper lexsorts the indices on every call
        return prim.bind(rows, cols, shifted[None, :], rhs[None, :, None], symbolic)[0, :, 0]

    x = klu(b)
    r = klujax.dot_f64.bind(ar, ac, values[None, :], x[None, :, None])[0, :, 0] - b  # unshifted residual
    if refine:
        x = x - klu(r)
    # r = -(shift) x is of the size of the LU's own rounding residual, so it tells singular from regular as well
    return _flag_singular(x, r, b, rtol, axis=0)


class SparseDirect(AbstractLinearSolver):
    """Sparse LU (KLU, via klujax) reusing one symbolic analysis per pattern; CPU, float64 inside.

    float32 values and rhs are solved in float64 and the result cast back to float32. The pattern must hold the
    diagonal (``SparsityPattern.from_entries`` ensures it) for exactly singular matrices to come back as NaN
    instead of raising.

    **Fields:**
    - ``singular_rtol``: a solve with ``max|A x - b| / max|b|`` above it returns NaN (``None``: no check).
    - ``refine``: one step of iterative refinement (a second factorization) to undo the diagonal shift that keeps
      exactly singular matrices from raising; ``False`` is about 1.5-2x faster and can lose up to ~2 digits on
      ill-conditioned matrices.
    """

    singular_rtol: float | None = eqx.field(static=True, default=DEFAULT_SINGULAR_RTOL)
    refine: bool = eqx.field(static=True, default=True)

    def for_newton(self) -> SparseDirect:
        """Without iterative refinement (half the cost: one factorization instead of two). Newton's residual
        test decides convergence, and the next iteration corrects the step's error (at most ~2 digits lost on
        ill-conditioned matrices, module docstring); the singularity check is kept."""
        return dataclasses.replace(self, refine=False)

    def init(self, pattern: SparsityPattern) -> _KLUState:
        _klujax()  # import now, at trace time, never inside the host callback
        n = pattern.n
        if _is_tracer(pattern.rows) or _is_tracer(pattern.cols):
            # pattern only known at run time: look its analysis up (or make it) from a host callback
            symbolic = jax.pure_callback(
                lambda r, c: _symbolic_address(np.asarray(r), np.asarray(c), n),
                jax.ShapeDtypeStruct((), jnp.uint64),
                pattern.rows,
                pattern.cols,
                vmap_method="sequential",
            )
        else:
            symbolic = jnp.asarray(_symbolic_address(np.asarray(pattern.rows), np.asarray(pattern.cols), n))
        return _KLUState(pattern=pattern, symbolic=symbolic)

    def solve(self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
        return self._solve(state, values, rhs, transpose=False)

    def solve_transpose(
        self, state: PyTree, values: Float[Array, " nnz"], rhs: Float[Array, " n"]
    ) -> Float[Array, " n"]:
        return self._solve(state, values, rhs, transpose=True)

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
            x = _klu_solve(p.rows, p.cols, state.symbolic, v64, b.astype(jnp.float64), t, self.refine,
                           self.singular_rtol)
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
