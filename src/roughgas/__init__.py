"""roughgas: driven granular gases of rough, inelastic, frictional spheres in JAX.

Modules (one concept each):
    collision   the three-parameter hard-sphere collision rule (r_n, r_t^m, mu)
    meanfield   mean-field theory for T_tr(t), T_rot(t): closures, steady states, diffrax solves
    cli         the ``roughgas`` command line

Importing the package switches JAX to float64 (see ``roughgas._config``).
"""

from . import _config  # noqa: F401  (x64 before anything creates an array)
from ._validate import ParameterError
from . import collision, meanfield

__version__ = "0.1.0"

__all__ = ["ParameterError", "collision", "meanfield", "__version__"]
