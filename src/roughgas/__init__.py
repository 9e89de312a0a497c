"""roughgas: driven granular gases of rough, inelastic, frictional spheres in JAX.

Modules (one concept each):
    collision   the three-parameter hard-sphere collision rule (r_n, r_t^m, mu)
    meanfield   mean-field theory for T_tr(t), T_rot(t): closures, steady states, diffrax solves
    contact     soft-sphere contact law mapped onto (r_n, r_t^m, mu)
    neighbors   cell list + candidate-pair list with explicit capacity and overflow flag
    integrator  the functional core of the soft-sphere engine (make_stepper -> init, step)
    simulate    soft-sphere runs of a scene: protocol, chunks, checkpoints, batches
    dsmc        direct simulation Monte Carlo of the homogeneous Enskog-Boltzmann equation
    dsmc_sequential  its compiled one-pair-at-a-time kernel (numba), the default method
    scenes      scene files (TOML) and the packaged paper scenes
    output      run results and run directories (CSV, meta.json, plot)
    fit         fitting MF parameters to temperature curves (optax), uncertainties, identifiability
    sweep       vmapped, sharded parameter sweeps of the theory and the simulator
    cli         the ``roughgas`` command line

Importing the package switches JAX to float64 (see ``roughgas._config``).
"""

from . import _config  # noqa: F401  (x64 before anything creates an array)
from ._validate import ParameterError
from . import collision, meanfield

__version__ = "0.1.0"

__all__ = ["ParameterError", "collision", "meanfield", "__version__"]
