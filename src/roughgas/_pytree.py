"""Pytree helpers shared by the engines."""

import jax
import jax.numpy as jnp


def _has_batch_hook(x) -> bool:
    return hasattr(type(x), "batch_compatible")


def stack(trees):
    """Stack a list of equal-structure pytrees (one per scene) along a new leading (batch) axis.

    Nodes whose class defines ``batch_compatible`` (``contact.ContactLaw``: its static
    ``compiled_model`` differs between scenes of different tangential laws) are first made to
    agree on their static fields by that classmethod, which gets the nodes at one place of
    every tree.
    """
    trees = list(trees)
    flat = [jax.tree_util.tree_flatten(t, is_leaf=_has_batch_hook) for t in trees]
    columns = [type(col[0]).batch_compatible(col) if _has_batch_hook(col[0]) else col
               for col in zip(*(leaves for leaves, _ in flat))]
    trees = [jax.tree_util.tree_unflatten(treedef, [col[k] for col in columns]) for k, (_, treedef) in enumerate(flat)]
    return jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *trees)
