"""jaxtyping shape annotations are enforced while the tests run (the import hook of pyproject's addopts)."""

import jax.numpy as jnp
import pytest
from jaxtyping import TypeCheckError

import corojax as cj
from corojax import rotations as rot
from corojax.elements import beam


def test_wrong_shapes_are_rejected_by_the_annotations():
    with pytest.raises(TypeCheckError, match="parameter 'p'"):
        rot.quat_mul(jnp.zeros(3), jnp.zeros(4))
    ref = beam.BeamReference(length=jnp.asarray(1.0), q_offset=jnp.tile(jnp.asarray([1.0, 0, 0, 0]), (2, 1)))
    sec = cj.BeamSection.rectangle(E=1.0, nu=0.0, width=1.0, height=1.0)
    with pytest.raises(TypeCheckError):
        beam.internal_force(jnp.zeros((3, 3)), jnp.zeros((2, 4)), ref, sec)
