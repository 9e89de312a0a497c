"""Package-wide JAX configuration, imported first by ``roughgas/__init__.py``.

The mean-field theory and the fits need float64 (steady states to rtol 1e-8, finite-difference
gradient checks to 1e-5), so x64 is switched on here, once, for the whole package. The
simulator chooses its own dtype explicitly where float32 was measured to be good enough.
"""

import jax

jax.config.update("jax_enable_x64", True)
