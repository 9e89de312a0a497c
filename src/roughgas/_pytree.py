"""Pytree helpers shared by the engines."""

import jax
import jax.numpy as jnp


def stack(trees):
    """Stack a list of equal-structure pytrees (one per scene) along a new leading (batch) axis."""
    return jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *trees)
