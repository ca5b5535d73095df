"""Accuracy of trajectory gradients through the diffrax path against central finite differences (a check too slow
to compile for the unit-test budget: the reverse-mode program of 500 fixed Tsit5 steps takes minutes to compile).

The flexible pendulum (4 elements, released at 0.3 rad below the horizontal), 0.5 s, Tsit5 with a constant step of
1 ms (fixed steps: the discrete solution is a smooth function of the parameters, so central differences resolve
its derivative; an adaptive controller adds ~1e-4 of step-selection noise). Misfit: mean squared distance of the
tip path (101 rows) to the path of other parameters. Parameters ``theta = (E, c_M, c_K, angle)``: Young's modulus,
both Rayleigh coefficients, the initial angle. Reverse mode: ``jax.value_and_grad`` with diffrax's
``RecursiveCheckpointAdjoint``; forward mode: ``jax.jacfwd`` with ``diffrax.ForwardMode()``; central differences
with relative steps 1e-4.

    python benchmarks/trajectory_gradients.py [--out FILE]

Prints machine-tagged JSON (relative errors, compile and run times).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import corojax as cj  # noqa: E402
from _common import emit, machine  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

N_ELEMENTS, LENGTH, ROWS, T_END, DT = 4, 1.0, 100, 0.5, 1e-3
NAMES = ("E", "rayleigh_mass", "rayleigh_stiffness", "angle")
THETA_TRUE = np.array([5.0e6, 0.5, 1.0e-4, 0.3])
THETA = THETA_TRUE * np.array([1.1, 0.8, 1.3, 1.05])


def pendulum(E, angle) -> cj.Model:
    """:func:`corojax.scenes.flexible_pendulum` (4 elements) released at ``angle`` (rad) below the horizontal."""
    sec = cj.BeamSection.circle(E=E, nu=0.5, radius=0.02, density=1100.0)
    sc = cj.Scene()
    tip = LENGTH * jnp.stack([jnp.cos(angle), jnp.zeros_like(angle), -jnp.sin(angle)])
    ids = sc.add_beam_line([0.0, 0.0, 0.0], tip, n=N_ELEMENTS, section=sec, up=(0.0, 0.0, 1.0))
    sc.fix(ids[0], "x y z rx rz")
    sc.add_gravity((0.0, 0.0, -9.81))
    return sc.build()


def tip_path(theta, adjoint=None):
    """Tip positions ``(ROWS + 1, 3)`` over ``T_END`` for ``theta = (E, c_M, c_K, angle)``."""
    integrator = cj.Diffrax(diffrax.Tsit5(), diffrax.ConstantStepSize(), dt0=DT, adjoint=adjoint)
    damping = cj.RayleighDamping(mass=theta[1], stiffness=theta[2])
    traj = cj.simulate(pendulum(theta[0], theta[3]), T_END, T_END / ROWS, integrator=integrator, damping=damping,
                       throw=False)
    return traj.x[:, -1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    measured = jax.jit(tip_path)(jnp.asarray(THETA_TRUE))

    def misfit(theta, adjoint=None):
        return jnp.mean(jnp.sum((tip_path(theta, adjoint) - measured) ** 2, axis=-1))

    t0 = time.perf_counter()
    value_and_grad = jax.jit(jax.value_and_grad(misfit))
    value, grad = jax.block_until_ready(value_and_grad(jnp.asarray(THETA)))
    first_reverse = time.perf_counter() - t0
    fd = []
    for i in range(4):
        e = jnp.zeros(4).at[i].set(1e-4 * THETA[i])
        fd.append(float(value_and_grad(jnp.asarray(THETA) + e)[0] - value_and_grad(jnp.asarray(THETA) - e)[0])
                  / (2e-4 * THETA[i]))
    t0 = time.perf_counter()
    forward = jax.block_until_ready(jax.jit(jax.jacfwd(lambda t: misfit(t, diffrax.ForwardMode())))(jnp.asarray(THETA)))
    first_forward = time.perf_counter() - t0
    grad, forward, fd = np.asarray(grad), np.asarray(forward), np.asarray(fd)
    out = {
        "benchmark": "trajectory_gradients",
        "platform": machine(),
        "load_average": os.getloadavg()[0],
        "misfit": float(value),
        "parameters": dict(zip(NAMES, THETA.tolist())),
        "reverse": dict(zip(NAMES, grad.tolist())),
        "forward": dict(zip(NAMES, forward.tolist())),
        "central_differences": dict(zip(NAMES, fd.tolist())),
        "relative_error_reverse_vs_fd": dict(zip(NAMES, (np.abs(grad - fd) / np.abs(fd)).tolist())),
        "relative_difference_forward_vs_reverse": dict(zip(NAMES, (np.abs(forward - grad) / np.abs(grad)).tolist())),
        "first_call_s": {"reverse": first_reverse, "forward": first_forward},
    }
    emit(out, args.out)


if __name__ == "__main__":
    main()
