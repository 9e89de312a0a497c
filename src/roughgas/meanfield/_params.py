r"""Parameters of the mean-field theory and the kinetic quantities derived from them.

Units: the package default is diameter sigma = 1, mass m = 1, k_B = 1; temperatures are
energies per degree of freedom (T_tr = m <|v|^2>/2, T_rot = I <w^2>); the driving amplitude
xi0 has units velocity / sqrt(time), so m xi0^2 is an energy per unit time.

    n   = N / L^2 = 4 phi / (pi sigma^2)                    number density
    chi = (1 - 7 phi / 16) / (1 - phi)^2                    Verlet-Levesque g(sigma), 2D
    nu  = 2 n sigma chi sqrt(pi T_tr / m)                   Enskog collisions per particle per time
    G   = 2 nu / sqrt(T_tr) = 4 sigma n chi sqrt(pi / m)

(The paper writes ``a`` for sigma in G and omega while calling 2a the diameter; read with
``a`` the radius, every rate would halve. See README, "two inconsistencies".)
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..parameters import BY_SHORT
from ..collision import CollisionRule, validate_collision_parameters
from ._format import values_repr

from ..parameters import MAX_AREA_FRACTION  # noqa: E402,F401  (densest packing of discs, re-exported)


class MeanFieldParams(eqx.Module):
    """Physical parameters of a homogeneously driven 2D layer of rough spheres.

    Every field is an array (a pytree leaf), so the whole module can be differentiated,
    vmapped (give fields a leading batch axis) and passed through ``jit``. Concrete values are
    validated at construction; tracers are not checked.

    Attributes:
        normal_restitution: r_n in [0, 1].
        max_tangential_restitution: r_t^m in [-1, 1].
        friction: Coulomb mu >= 0 (inf: constant r_t = r_t^m).
        area_fraction: phi in (0, 0.9069) (hexagonal close packing excluded).
        driving_amplitude: xi0 >= 0 [velocity / sqrt(time)]; 0 is free cooling.
        diameter: sigma > 0 [length].
        mass: m > 0 [mass].
        inertia_factor: q = I / (m a^2) > 0 (2/5 for solid spheres).
    """

    normal_restitution: jnp.ndarray = eqx.field(converter=jnp.asarray)
    max_tangential_restitution: jnp.ndarray = eqx.field(converter=jnp.asarray)
    friction: jnp.ndarray = eqx.field(converter=jnp.asarray, default=jnp.inf)
    area_fraction: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.34)
    driving_amplitude: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    diameter: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    mass: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    inertia_factor: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.4)

    def __check_init__(self):
        validate_collision_parameters(
            self.normal_restitution, self.max_tangential_restitution, self.friction, self.inertia_factor
        )
        for short in ("phi", "xi0", "diameter", "mass"):
            BY_SHORT[short].check(getattr(self, BY_SHORT[short].name))

    def __repr__(self) -> str:
        return values_repr(self)

    def broadcast(self) -> "MeanFieldParams":
        """All fields broadcast to one common shape (so ``jax.vmap`` can map every field)."""
        import jax

        leaves = jax.tree_util.tree_leaves(self)
        shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in leaves))
        return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, shape), self)

    @property
    def collision_rule(self) -> CollisionRule:
        return CollisionRule(
            self.normal_restitution, self.max_tangential_restitution, self.friction, self.inertia_factor
        )

    @property
    def radius(self):
        return 0.5 * self.diameter

    @property
    def number_density(self):
        """n = 4 phi / (pi sigma^2) [1 / length^2]."""
        return 4.0 * self.area_fraction / (jnp.pi * self.diameter**2)


def pair_correlation(area_fraction):
    """Verlet-Levesque contact value chi = (1 - 7 phi/16) / (1 - phi)^2 (2D, dimensionless)."""
    phi = jnp.asarray(area_fraction)
    return (1.0 - 7.0 * phi / 16.0) / (1.0 - phi) ** 2


def rate_prefactor(params: MeanFieldParams):
    """G = 4 sigma n chi sqrt(pi / m) [1 / (time sqrt(energy))]."""
    return 4.0 * params.diameter * params.number_density * pair_correlation(params.area_fraction) * jnp.sqrt(jnp.pi / params.mass)


def collision_frequency(params: MeanFieldParams, T_tr):
    """Enskog collision frequency per particle nu = 2 n sigma chi sqrt(pi T_tr / m) [1 / time]."""
    return 0.5 * rate_prefactor(params) * jnp.sqrt(T_tr)
