# Generator of notebooks/parameter_identification.ipynb (the notebook is generated from this file: edit here).
# Usage: python notebooks/drafts/make_parameter_identification.py notebooks/parameter_identification.ipynb
import json, sys

cells = []
def md(s): cells.append({"cell_type": "markdown", "id": f"cell-{len(cells)}", "metadata": {}, "source": s.strip("\n").splitlines(True)})
def code(s): cells.append({"cell_type": "code", "id": f"cell-{len(cells)}", "metadata": {}, "execution_count": None, "outputs": [],
                           "source": s.strip("\n").splitlines(True)})

md(r"""
# Parameter identification: stiffness and damping of a cantilever

A horizontal rod (1 m, radius 2 cm, `E` = 50 MPa, density 1100, 3 elements, lumped mass) is clamped at the origin
and released from its straight reference shape under gravity: it swings down and oscillates about its sagged shape
(linear beam theory: static sag 0.27 L, first bending frequency 7.5 rad/s) while mass-proportional Rayleigh
damping `c_M` (1/s, about 7% of critical) takes the motion out. We "measure" its tip trajectory over 3 s (a
simulation with the true parameters plus 1% noise, fixed seed) and recover Young's modulus `E` and `c_M` from a
start 30% off, with a Levenberg-Marquardt least-squares solver (optimistix). Both are well identifiable: the
frequency grows like `sqrt(E)` and the sag falls like `1/E`, and the decay rate of the oscillation is `c_M / 2`.

The residuals are the tip positions of every time step minus the measurements. Their derivatives with respect to
the parameters come from differentiation through the HHT integrator with `cj.CheckpointAdjoint`: every time step
is differentiated implicitly (`du = -K^-1 dR/dtheta` with the exact effective tangent), never through its Newton
iterations. The whole fit (simulations, derivatives, solver iterations) is one compiled program.
""")
code(r"""
import time

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")  # headless in CI; remove to draw inline in Jupyter
import matplotlib.pyplot as plt
import numpy as np
import optimistix as optx

import corojax as cj

TRUE = np.array([5.0e7, 1.0])  # E (Pa), c_M (1/s)
T_END, DT = 3.0, 0.01          # 300 HHT steps, every one saved (301 rows)
HHT = cj.HHT(alpha=-0.1, tol=1e-12, adjoint=cj.CheckpointAdjoint(levels=0))  # implicit step derivatives


def tip_xz(theta):
    # tip positions (rows, 2) in the x-z plane for theta = (E, c_M); the scene is built from the traced E
    section = cj.BeamSection.circle(E=theta[0], nu=0.3, radius=0.02, density=1100.0)
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], n=3, section=section, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0])  # clamped: all six dofs
    sc.add_gravity((0.0, 0.0, -9.81))
    damping = cj.RayleighDamping(mass=theta[1])
    traj = cj.simulate(sc.build(), T_END, DT, integrator=HHT, mass=cj.LumpedMass(), damping=damping, throw=False)
    return traj.x[:, -1][:, jnp.array([0, 2])]  # the tip stays in the x-z plane


# XLA:CPU compiles these programs ~2x faster with its classic loop emitters than with its newer fusion emitters,
# and they run no slower (measured on 2 cores: the fit compiles in 33 s instead of 63 s); other backends get no
# option.
FAST_COMPILE = {"xla_cpu_use_fusion_emitters": False} if jax.default_backend() == "cpu" else {}


def compile_fast(fn, *args):
    lowered = jax.jit(fn).lower(*args)
    try:
        return lowered.compile(FAST_COMPILE)
    except jax.errors.JaxRuntimeError:  # an XLA without this option
        return lowered.compile()
""")
md(r"""
## Measurements
The true trajectory plus Gaussian noise of 1% of the tip's range of motion in x and in z (seed 0).
""")
code(r"""
t0 = time.perf_counter()
simulate_tip = compile_fast(tip_xz, jnp.asarray(TRUE))  # compiled once, reused for the plot
exact = np.asarray(simulate_tip(jnp.asarray(TRUE)))
t = np.linspace(0.0, T_END, exact.shape[0])
sigma = 0.01 * (exact.max(axis=0) - exact.min(axis=0))
rng = np.random.default_rng(0)
measured = exact + sigma * rng.standard_normal(exact.shape)
print(f"simulated {len(t)} rows in {time.perf_counter() - t0:.1f} s (compile included); "
      f"tip z from {exact[:, 1].min():.3f} to {exact[:, 1].max():.3f} m; noise sigma (x, z) = {sigma} m")
""")
md(r"""
## Fit
Parameters are scaled by the initial guess (`theta = p * THETA0`, so the solver works on numbers of order one);
residuals are divided by the noise level. The solver stops when the relative changes of the parameters and of the
residuals between two steps are below `1e-4`; near the solution the steps shrink fast (the last one changes the
parameters by ~1e-6, far below their statistical uncertainty, next section).

With two parameters, forward mode gives the whole Jacobian in one pass through the march (`jax.jacfwd`: both
directions batched). A `jax.custom_jvp` hands it to the solver as the derivative of the residuals, so the solver's
linear algebra works on a 602 x 2 matrix instead of re-running the linearized simulation for every product; the
Jacobian is also returned (as auxiliary output) for the standard errors. The simulation and its Jacobian are traced
once (`jax.closure_convert`; optimistix traces the residual function more than once and tracing the march takes
seconds).
""")
code(r"""
THETA0 = TRUE * np.array([1.3, 0.7])  # 30% off


def _path_and_jacobian(p):
    jac, path = jax.jacfwd(lambda p: (tip_xz(p * THETA0),) * 2, has_aux=True)(p)
    return path, jac  # (rows, 2), (rows, 2, 2): d path / d p


t0 = time.perf_counter()
_traced, _consts = jax.closure_convert(_path_and_jacobian, jnp.ones(2))
t_trace = time.perf_counter() - t0


@jax.custom_jvp
def path_and_jacobian(p):
    return _traced(p, *_consts)


@path_and_jacobian.defjvp
def _path_and_jacobian_jvp(primals, tangents):
    (p,), (dp,) = primals, tangents
    path, jac = path_and_jacobian(p)
    # the path's derivative is exact; that of the Jacobian (second order) is never used and left zero
    return (path, jac), (jnp.einsum("rij,j->ri", jac, dp), jnp.zeros_like(jac))


def residuals(p, args):
    path, jac = path_and_jacobian(p)
    return ((path - measured) / sigma[None, :]).reshape(-1), (path, jac)


solver = optx.LevenbergMarquardt(rtol=1e-4, atol=1e-4)


def fit(p0):
    sol = optx.least_squares(residuals, solver, p0, has_aux=True, max_steps=50, throw=False)
    return sol.value, sol.aux, sol.stats["num_steps"], sol.result


t0 = time.perf_counter()
fit_compiled = compile_fast(fit, jnp.ones(2))
t1 = time.perf_counter()
value, (path, jac), steps, result = fit_compiled(jnp.ones(2))
value = np.asarray(value)
t2 = time.perf_counter()
fitted = value * THETA0
assert result == optx.RESULTS.successful, result
print(f"simulation and Jacobian traced in {t_trace:.1f} s; fit compiled in {t1 - t0:.1f} s, solved in {t2 - t1:.1f} s "
      f"({int(steps)} Levenberg-Marquardt steps)")
""")
md(r"""
## Recovered values and their standard errors
With residuals scaled by the noise level, the covariance of the estimate is `s^2 (J^T J)^-1`, `J` the Jacobian of
the scaled residuals at the solution and `s^2 = |r|^2 / (m - 2)` (close to 1 when the model explains the data up
to the noise). The errors are no larger than about one standard error: the estimate is limited by the noise,
not by the solver.
""")
code(r"""
r = ((np.asarray(path) - measured) / sigma).reshape(-1)
J = (np.asarray(jac) / sigma[None, :, None]).reshape(r.size, 2)
s2 = r @ r / (r.size - 2)
se = np.sqrt(s2 * np.diag(np.linalg.inv(J.T @ J))) * THETA0  # in the units of theta
error = fitted / TRUE - 1.0
print(f"s^2 = {s2:.3f} ({r.size} residuals)")
print(f"{'':5s}{'true':>10s}{'start':>10s}{'fitted':>12s}{'error':>9s}{'std err':>9s}")
for name, true, start, found, e, s in zip(("E", "c_M"), TRUE, THETA0, fitted, error, se):
    print(f"{name:5s}{true:10.4g}{start:10.4g}{found:12.6g}{100 * e:+8.3f}%{100 * s / found:8.3f}%")
assert np.all(np.abs(error) < 0.01), "identification missed a parameter by more than 1%"
assert np.all(se / fitted < 0.005), "the data do not determine the parameters to 0.5%"
""")
md(r"""
## Fitted versus measured trajectories
""")
code(r"""
path = np.asarray(path)
start_path = np.asarray(simulate_tip(jnp.asarray(THETA0)))
fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
for ax, k, label in zip(axes, (0, 1), ("x", "z")):
    ax.plot(t, measured[:, k], ".", ms=2, color="0.5", label="measured (1% noise)")
    ax.plot(t, start_path[:, k], ":", label="start (30% off)")
    ax.plot(t, path[:, k], "-", label="fitted")
    ax.set(xlabel="t (s)", ylabel=f"tip {label} (m)")
axes[0].legend(loc="lower right")
fig.suptitle("cantilever released under gravity: tip trajectory")
fig.tight_layout()
""")

nb = {"cells": cells, "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
                                   "language_info": {"name": "python"}}, "nbformat": 4, "nbformat_minor": 5}
json.dump(nb, open(sys.argv[1], "w"), indent=1)
