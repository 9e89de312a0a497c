"""Package-wide JAX configuration, imported first by ``roughgas/__init__.py``.

The mean-field theory and the fits need float64 (steady states to rtol 1e-8, finite-difference
gradient checks to 1e-5), so x64 is switched on here, once, for the whole package. The
simulator chooses its own dtype explicitly where float32 was measured to be good enough.
"""

import jax

jax.config.update("jax_enable_x64", True)


def _cpu_compiler_options() -> dict:
    """XLA options for the engines' compiled chunks: no YNNPACK fusions on the CPU backend.

    XLA's CPU backend lowers float64 reductions and some elementwise fusions to YNNPACK by
    default; for the engines' many small O(N) kernels its own loops are faster: the uniform
    soft-sphere step at N = 11025 went from 9.4e6 to 2.0e7 particle-steps/s and a multistep
    window from 4.3e7 to 6.3e7 effective particle-steps/s (2 shared cores, same process, best
    of 7). Passed per jit (``compiler_options``), never as a process-wide flag; empty where
    this jaxlib does not know the option. It changes summation order (last bits), not results.
    """
    opts = {"xla_cpu_experimental_ynn_fusion_type": ""}
    try:
        jax.jit(lambda x: x + 1.0, compiler_options=opts).lower(1.0).compile()
    except Exception:  # a jax / XLA without the option: default lowering
        return {}
    return opts


#: ``jax.jit(..., **JIT_OPTIONS)`` for the engines' chunk functions.
CPU_COMPILER_OPTIONS = _cpu_compiler_options()
JIT_OPTIONS = {"compiler_options": CPU_COMPILER_OPTIONS} if CPU_COMPILER_OPTIONS else {}
