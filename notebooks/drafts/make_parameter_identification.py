# DRAFT generator of notebooks/parameter_identification.ipynb (not yet executed: see the hhtgrad report).
# Usage: python notebooks/drafts/make_parameter_identification.py notebooks/parameter_identification.ipynb
import json, sys

cells = []
def md(s): cells.append({"cell_type": "markdown", "id": f"cell-{len(cells)}", "metadata": {}, "source": s.strip("\n").splitlines(True)})
def code(s): cells.append({"cell_type": "code", "id": f"cell-{len(cells)}", "metadata": {}, "execution_count": None, "outputs": [],
                           "source": s.strip("\n").splitlines(True)})

md(r"""
# Parameter identification: stiffness and damping of a flexible pendulum

A soft rod (1 m, radius 2 cm, 3 elements, lumped mass) hinged at one end swings under gravity and bends while it
swings. We "measure" its tip trajectory (a simulation with the true parameters plus 1% noise, fixed seed) and
recover Young's modulus `E` and the mass-proportional Rayleigh damping coefficient `c_M` from a start 30% off, with
a Levenberg-Marquardt least-squares solver (optimistix).

The residuals are the tip positions of every saved row minus the measurements. Their derivatives with respect to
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

TRUE = np.array([5.0e6, 0.8])  # E (Pa), c_M (1/s)
T_END, DT, SAVE_EVERY = 1.0, 0.005, 2   # 200 HHT steps, 101 saved rows
HHT = cj.HHT(alpha=-0.1, tol=1e-12, adjoint=cj.CheckpointAdjoint(levels=0))  # implicit step derivatives


def tip_path(theta):
    # tip positions (rows, 3) for theta = (E, c_M); the scene is built from the traced E
    sc = cj.scenes.flexible_pendulum(n=3, E=theta[0])
    damping = cj.RayleighDamping(mass=theta[1])
    traj = cj.simulate(sc.build(), T_END, DT, integrator=HHT, mass=cj.LumpedMass(), damping=damping,
                       save_every=SAVE_EVERY, throw=False)
    return traj.t, traj.x[:, -1]
""")
md(r"""
## Measurements
The true trajectory plus Gaussian noise of 1% of the tip's range of motion (seed 0), in x and z.
""")
code(r"""
t0 = time.perf_counter()
simulate_tip = jax.jit(tip_path)  # compiled once, reused for the plot
t, exact = simulate_tip(jnp.asarray(TRUE))
t, exact = np.asarray(t), np.asarray(exact)
sigma = 0.01 * (exact.max(axis=0) - exact.min(axis=0))
rng = np.random.default_rng(0)
measured = exact + sigma * rng.standard_normal(exact.shape)
print(f"simulated {len(t)} rows in {time.perf_counter() - t0:.1f} s (compile included); noise sigma = {sigma[[0, 2]]} m")
""")
md(r"""
## Fit
Parameters are scaled by the initial guess (`theta = p * THETA0`, so the solver works on numbers of order one);
residuals are divided by the noise level. The solver stops when the relative change of the parameters and of the
cost is below `1e-8`.
""")
code(r"""
THETA0 = TRUE * np.array([1.3, 0.7])  # 30% off


def residuals(p, args):
    _, path = tip_path(p * THETA0)
    r = (path - measured)[:, [0, 2]] / sigma[[0, 2]]  # the tip stays in the x-z plane
    return r.reshape(-1), path


solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8)
t0 = time.perf_counter()


@jax.jit
def fit(p0):
    sol = optx.least_squares(residuals, solver, p0, has_aux=True, max_steps=50, throw=False)
    return sol.value, sol.aux, sol.stats["num_steps"], sol.result


value, path, steps, result = fit(jnp.ones(2))
fitted = np.asarray(value) * THETA0
print(f"fit in {time.perf_counter() - t0:.1f} s (compile included), {int(steps)} steps, {result}")
for name, true, start, found in zip(("E", "c_M"), TRUE, THETA0, fitted):
    print(f"{name:4s} true {true:.5g}  start {start:.5g}  fitted {found:.5g}  error {100 * (found / true - 1):+.3f}%")
assert result == optx.RESULTS.successful
assert np.all(np.abs(fitted / TRUE - 1.0) < 0.01), "identification missed a parameter by more than 1%"
""")
md(r"""
## Fitted versus measured trajectories
""")
code(r"""
path = np.asarray(path)
start_path = np.asarray(simulate_tip(jnp.asarray(THETA0))[1])
fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
for ax, k, label in zip(axes, (0, 2), ("x", "z")):
    ax.plot(t, measured[:, k], ".", ms=3, color="0.5", label="measured (1% noise)")
    ax.plot(t, start_path[:, k], ":", label="start (30% off)")
    ax.plot(t, path[:, k], "-", label="fitted")
    ax.set(xlabel="t (s)", ylabel=f"tip {label} (m)")
axes[0].legend()
fig.suptitle("flexible pendulum: tip trajectory")
fig.tight_layout()
""")

nb = {"cells": cells, "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
                                   "language_info": {"name": "python"}}, "nbformat": 4, "nbformat_minor": 5}
json.dump(nb, open(sys.argv[1], "w"), indent=1)
