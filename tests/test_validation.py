"""Bad input is refused loudly: ValueError naming the item at Scene.build() / the solve; traced values through the
result status; solver failures as statuses with the last converged state."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import corojax as cj
from corojax import validation

SEC = cj.BeamSection.rectangle(E=1e7, nu=0.3, width=1.0, height=1.0)


def _cantilever(section=SEC, n=2, **kw):
    sc = cj.Scene()
    ids = sc.add_beam_line([0, 0, 0], [1.0, 0, 0], n=n, section=section, **kw)
    sc.fix(ids[0])
    return sc, ids


def _raw(**change):
    fields = dict(E=1e7, G=4e6, A=1.0, Iy=0.1, Iz=0.1, J=0.14, density=0.0)
    fields.update(change)
    return cj.BeamSection(**fields)


def _duplicate_beam(sc, ids):
    sc.add_beam(ids[0], ids[1], SEC)


def _coincident_nodes(sc, ids):
    sc.add_beam_line([1.0, 0, 0], [2.0, 0, 0], n=1, section=SEC)  # a new node at the tip, not the tip node


def _nearly_zero_length(sc, ids):
    a = sc.add_node([1.0 + 1e-9, 0, 0])
    sc.add_beam(ids[-1], a, SEC)


def _nearly_parallel_up(sc, ids):
    b = sc.add_node([1.0, 1.0, 0])
    sc.add_beam(ids[-1], b, SEC, up=(0, 1.0, 1e-8))


def _zero_up(sc, ids):
    b = sc.add_node([1.0, 1.0, 0])
    sc.add_beam(ids[-1], b, SEC, up=(0, 0, 0))


def _float32_positions(sc, ids):
    b = sc.add_node(jnp.asarray([1.0, 1.0, 0.0], jnp.float32))
    sc.add_beam(ids[-1], b, SEC)


def _float32_section(sc, ids):
    b = sc.add_node([1.0, 1.0, 0.0])
    sc.add_beam(ids[-1], b, cj.BeamSection.rectangle(E=jnp.float32(1e7), nu=0.3, width=1.0, height=1.0))


def _float32_load(sc, ids):
    sc.add_load(ids[-1], force=np.array([0.0, 0.0, 1.0], np.float32))


@pytest.mark.parametrize(
    "corrupt, match",
    [
        (_duplicate_beam, r"beams 0 and 2 both join nodes 0 and 1"),
        (_coincident_nodes, r"nodes 2 and 3 are at the same position .* reuse node 2"),
        (_nearly_zero_length, r"beam 2 \(nodes 2 -> 3\) has zero or nearly zero length 1e-09"),
        (_nearly_parallel_up, r"beam 2 .* up vector .* parallel to the beam axis"),
        (_zero_up, r"beam 2 .* parallel to the beam axis \(or zero\)"),
        (_float32_positions, r"position of node 3 is float32 but the model is built in float64"),
        (_float32_section, r"section constant E of beam 2 is float32 .* mixes float32 and float64"),
        (_float32_load, r"force on node 2 is float32 .* Scene.build\(dtype=jnp.float32\)"),
    ],
    ids=lambda v: getattr(v, "__name__", "")[1:],
)
def test_invalid_scene_raises_at_build(corrupt, match):
    sc, ids = _cantilever()
    corrupt(sc, ids)
    with pytest.raises(ValueError, match=match):
        sc.build()


@pytest.mark.parametrize("name", ["E", "G", "A", "Iy", "Iz", "J", "density"])
@pytest.mark.parametrize("value", [0.0, -1.0, np.nan, np.inf])
def test_invalid_section_constant_is_named(name, value):
    if name == "density" and value == 0.0:
        _cantilever(_raw(density=0.0))[0].build()  # massless members are fine for statics
        return
    sc, _ = _cantilever(_raw(**{name: value}))
    with pytest.raises(ValueError, match=rf"beam 0: section constant {name} = .* must be finite and"):
        sc.build()


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda sc: sc.add_load(5, force=(1.0, 0, 0)), r"add_load: unknown node id 5 \(the scene has 3 nodes\)"),
        (lambda sc: sc.add_load(True, force=(1.0, 0, 0)), r"node ids are integers"),
        (lambda sc: sc.fix(1, "x yy"), r"fix\(node 1\): unknown dof name 'yy'; use 'all' or any of x y z rx ry rz"),
        (lambda sc: sc.add_beam(0, 3, SEC), r"beam 2: unknown node id 3"),
        (lambda sc: sc.add_beam(1, 1, SEC), r"beam 2 connects node 1 to itself"),
        (lambda sc: sc.add_node([0.0, 0.0, 2.0], q=[0.6, 0.0, 0.0, 0.6]), r"node 3 must be a unit quaternion"),
        (lambda sc: sc.add_node([0.0, 0.0, 2.0], q=[np.nan, 0.0, 0.0, 1.0]), r"quaternion of node 3 must be finite"),
        (lambda sc: sc.add_load(2, force=(np.inf, 0, 0)), r"force on node 2 must be finite"),
        (lambda sc: sc.add_load(2, moment=(0, 0)), r"moment on node 2 must have shape \(3,\)"),
        (lambda sc: sc.add_gravity((0, 0, "g")), r"gravity must be real numbers"),
    ],
)
def test_invalid_call_raises_immediately(call, match):
    sc, _ = _cantilever()
    with pytest.raises(ValueError, match=match):
        call(sc)


def test_float64_inputs_in_a_float32_model_are_the_requested_conversion():
    sc, ids = _cantilever()
    sc.add_load(ids[-1], force=jnp.asarray([0.0, 0.0, -1.0]))
    assert sc.build(dtype=jnp.float32).x0.dtype == jnp.float32
    sc32 = cj.Scene()
    ids = sc32.add_beam_line(jnp.zeros(3, jnp.float32), jnp.asarray([1.0, 0, 0], jnp.float32), n=2, section=SEC)
    with pytest.raises(ValueError, match="position of node 0 is float32"):
        sc32.build()
    assert sc32.build(dtype=jnp.float32).x0.dtype == jnp.float32


@pytest.mark.parametrize(
    "supports, match",
    [
        ({0: "x y z"}, r"rotation about x through \(0.5, 0, 0\), rotation about z through \(0, 0, 0\), rotation about "
                       r"y through \(0, 0, 0\) of nodes 0..2 are unconstrained"),
        ({0: "x y z", 2: "y z"}, r"mechanism for a static solve: rotation about x through \(0.5, 0, 0\) of nodes 0..2 is"
                                 r" unconstrained\. Fix more dofs"),
        ({0: "x y z rx", 2: "z"}, r"rotation about z through \(0, 0, 0\) of nodes 0..2 is unconstrained"),
        ({}, r"every rigid-body motion \(no supports\) of nodes 0..2"),
        ({1: "x z rx ry rz"}, r"translation along y of nodes 0..2 is unconstrained"),
    ],
)
def test_mechanism_names_the_free_motion(supports, match):
    sc = cj.Scene()
    ids = sc.add_beam_line([0, 0, 0], [1.0, 0, 0], n=2, section=SEC)
    for node, dofs in supports.items():
        sc.fix(node, dofs)
    sc.add_load(ids[1], force=(0.0, 0.0, -1.0))
    model = sc.build()
    with pytest.raises(ValueError, match=match):
        cj.solve_static(model, steps=1)
    with pytest.raises(ValueError, match="mechanism"):
        cj.arc_length(model, ds=0.1, max_steps=2)


def test_loose_part_is_a_mechanism_and_supported_frame_is_not():
    sc, ids = _cantilever()
    loose = sc.add_beam_line([0, 1.0, 0], [1.0, 1.0, 0], n=3, section=SEC)
    with pytest.raises(ValueError, match=r"every rigid-body motion \(no supports\) of nodes 3..6 is unconstrained"):
        cj.solve_static(sc.build())
    sc.add_beam(ids[-1], loose[-1], SEC)  # joined to the clamped part: a frame, no free motion left
    model = sc.build()
    fixed = ~np.isin(np.arange(6 * model.n_nodes), model.dofs.free.array).reshape(-1, 6)
    assert validation.unconstrained_motions(np.asarray(model.x0), np.asarray(model.q0), [model.beams.nodes.array], fixed) == []
    validation.check_mechanism(model)


def test_mechanism_answer_is_kept_per_input_content():
    """The check's answer is kept by the content of its inputs: a repeated check of a mechanism raises again with
    the same message, a model with other supports but the same nodes gets its own answer, and the store stays
    bounded."""
    free = cj.Scene()
    free.add_beam_line([0, 0, 0], [1.0, 0, 0], n=2, section=SEC)
    free.fix(0, "x y z")
    mechanism = free.build()
    messages = []
    for _ in range(2):
        with pytest.raises(ValueError, match="mechanism") as err:
            validation.check_mechanism(mechanism)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    free.fix(0, "rx ry rz")  # the same nodes, now clamped: no longer a mechanism
    validation.check_mechanism(free.build())
    for k in range(validation._MECHANISM_CACHE_SIZE + 5):
        sc = cj.Scene()
        sc.add_beam_line([0, 0, 0], [1.0 + k, 0, 0], n=2, section=SEC)
        sc.fix(0, "all")
        validation.check_mechanism(sc.build())
    assert len(validation._MECHANISM_CACHE) == validation._MECHANISM_CACHE_SIZE
    with pytest.raises(ValueError, match="mechanism"):  # evicted long ago: computed again, same answer
        validation.check_mechanism(mechanism)


def test_rotated_node_frames_enter_the_rotation_dofs():
    """The rotation dofs are increments in the node frame: a node frame turned 90 degrees about z makes its local
    rx the world y rotation."""
    c = np.sqrt(0.5)
    sc = cj.Scene()
    a = sc.add_node([0.0, 0, 0], q=[c, 0.0, 0.0, c])
    b = sc.add_node([1.0, 0, 0])
    sc.add_beam(a, b, SEC)
    sc.fix(a, "x y z rx rz")  # node-frame rx = world y, node-frame rz = world z: world x rotation left free
    with pytest.raises(ValueError, match=r"rotation about x through \(0.5, 0, 0\) of nodes 0..1 is unconstrained"):
        cj.solve_static(sc.build())


# ------------------------------------------------------------------ traced values (scene built under jit)


def _traced_solve(E, x_end, load, fix_dofs="all"):
    sc = cj.Scene()
    ids = sc.add_beam_line(jnp.zeros(3), jnp.stack([x_end, 0.0, 0.0]), n=2,
                           section=cj.BeamSection.rectangle(E=E, nu=0.3, width=1.0, height=1.0))
    sc.fix(ids[0], fix_dofs)
    sc.add_load(ids[-1], force=jnp.stack([0.0, 0.0, load]))
    return cj.solve_static(sc.build(), steps=1, throw=False)


def test_traced_values_are_checked_inside_compiled_code_and_reported_per_item():
    """A batch (vmap) of scenes built from traced values: the invalid items get RESULTS.invalid_model, the valid
    ones solve; every state stays finite where the input was."""
    E = jnp.asarray([1e7, -1e7, 1e7, 1e7, jnp.nan, 2e7])
    x_end = jnp.asarray([1.0, 1.0, jnp.nan, 1.0, 1.0, 1.0])
    load = jnp.asarray([-1.0, -1.0, -1.0, jnp.inf, -1.0, -1.0])
    res = jax.jit(jax.vmap(_traced_solve))(E, x_end, load)
    invalid = np.asarray(res.status == cj.RESULTS.invalid_model)
    assert invalid.tolist() == [False, True, True, True, True, False]
    assert np.asarray(res.status == cj.RESULTS.successful).tolist() == (~invalid).tolist()
    assert not np.asarray(res.converged)[invalid].any()
    assert "traced" in cj.RESULTS[cj.RESULTS.invalid_model]
    tip = np.asarray(res.x[:, -1, 2])
    np.testing.assert_allclose(tip[0], 2.0 * tip[5], rtol=1e-6)  # linear: deflection ~ 1 / E
    assert np.isfinite(np.asarray(res.x)[[0, 1, 3, 4, 5]]).all()



def test_traced_mechanism_comes_back_as_a_status_with_a_finite_state():
    """Positions traced: the mechanism check cannot run in Python; the singular tangent is a status, not NaN."""
    res = jax.jit(_traced_solve, static_argnums=3)(1e7, 1.0, -1.0, "x y z")
    assert res.status == cj.RESULTS.singular_tangent
    assert bool(jnp.all(jnp.isfinite(res.x))) and bool(jnp.all(jnp.isfinite(res.q)))


# ------------------------------------------------------------------ failures inside the solvers


def test_static_divergence_keeps_the_last_converged_level():
    sc, ids = _cantilever(n=4)
    sc.add_load(ids[-1], moment=(0.0, -2.0 * np.pi * float(SEC.E * SEC.Iy), 0.0))  # one full turn
    model = sc.build()
    res = cj.solve_static(model, steps=4, max_iterations=4, max_cutbacks=1, throw=False)
    assert res.status == cj.RESULTS.newton_failed and "Newton-Raphson did not converge" in res.message
    reached = np.asarray(res.converged)
    assert not reached.all()
    k = int(np.argmin(reached))  # the first level not reached; the state is the last converged one
    assert float(res.load_factor) < (k + 1) / 4
    for leaf in (res.x, res.q, res.path.x, res.path.q):
        assert bool(jnp.all(jnp.isfinite(leaf)))
    with pytest.raises(cj.SolverError, match="reached load factor") as info:
        cj.solve_static(model, steps=4, max_iterations=4, max_cutbacks=1)
    np.testing.assert_array_equal(np.asarray(info.value.result.x), np.asarray(res.x))


def test_hht_step_below_the_minimum_is_a_status_with_the_last_state():
    """One Newton iteration per attempt and one halving: the step size would have to go below dt / 2."""
    sc, ids = _cantilever(cj.BeamSection.rectangle(E=1e7, nu=0.3, width=0.1, height=0.1, density=1000.0), n=2)
    sc.add_load(ids[-1], force=(0.0, 0.0, -100.0))
    model = sc.build()
    hht = cj.HHT(alpha=-0.1, max_iterations=1, max_cutbacks=1)
    traj = cj.simulate(model, t_end=0.02, dt=0.01, integrator=hht, mass=cj.LumpedMass(), throw=False)
    assert traj.status == cj.RESULTS.step_failed and "halved down to its smallest" in traj.message
    assert not bool(traj.converged[-1])
    for leaf in (traj.x, traj.q, traj.v, traj.w, traj.energy):
        assert bool(jnp.all(jnp.isfinite(leaf)))
    with pytest.raises(cj.SolverError, match=r"reached t = ") as info:
        cj.simulate(model, t_end=0.02, dt=0.01, integrator=hht, mass=cj.LumpedMass())
    np.testing.assert_array_equal(np.asarray(info.value.result.x), np.asarray(traj.x))


def test_inertia_constants_are_checked_inside_compiled_code():
    """``invalid_values`` (the in-program check of traced values): a ``rho_*`` inertia constant may be NaN
    (unset) or finite and >= 0; negative or infinite is invalid."""
    model = cj.scenes.bend_45(n=2).build()
    assert not bool(validation.invalid_values(model))
    for name in ("rho_A", "rho_Ix", "rho_Iy", "rho_Iz"):
        for value, bad in ((2.0, False), (0.0, False), (jnp.nan, False), (-1.0, True), (jnp.inf, True)):
            m = eqx.tree_at(lambda m, n=name: getattr(m.beams.section, n), model, jnp.full((2,), value))
            assert bool(validation.invalid_values(m)) is bad, (name, value)
