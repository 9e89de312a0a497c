r"""Fit mean-field parameters to measured temperature curves T_tr(t), T_rot(t).

Data: one or more runs, each with sample times t_i [time] (t = 0 when driving starts), measured
T_tr(t_i), T_rot(t_i) [energy] and the run's fixed parameters (a ``MeanFieldParams``, usually
``Scene.meanfield_params``). The theory (the MF equations of ``meanfield.temperature_rates`` with
the chosen closure) starts at the run's first sample, T_tr(0) = T_tr,data(t_0),
T_rot(0) = T_rot,data(t_0), and times are counted from t_0, unless the initial temperatures are
freed (``T0``, ``Trot0``).

Integration: the same variables as ``meanfield.solve``, y = (log T_tr, T_rot/T_tr), but with
classical RK4 at a fixed number of steps per sample interval in a ``lax.scan`` instead of
diffrax's adaptive solver: reverse-mode derivatives of a scan compile ~4x faster than those of
diffrax's checkpointed while loop, and a fit compiles one such derivative per problem shape.
The step h obeys h lambda <= 0.3 for the largest rate lambda of the data (see
``_default_substeps``); after the fit the error is estimated by step doubling,
(16/15) max |log T_K - log T_2K|, reported as ``integration_error``, and the fit is repeated
with twice the steps if it exceeds 1% of the smallest per-sample error sigma
(tests/test_fit.py checks the RK4 curves against ``meanfield.solve``).

Discrepancy (the loss, a chi-square of log temperatures):

    chi^2(theta) = sum_runs sum_{k in (tr, rot)} sum_i  w_{k,i} [log T_k^MF(t_i; theta) - log T_k,data(t_i)]^2,
    w_{k,i} = 1 / (sigma_k^2 g_k).

sigma_k is the statistical error of one sample of log T_k. A temperature measured on N particles
fluctuates by a *relative* amount (~ sqrt(2 / (d N)) for d degrees of freedom, plus collective
fluctuations) that does not depend on T, so one sigma_k per run and observable is the model.
When not given it is estimated from the data: the standard deviation of log T_k about a
straight-line fit over the steady part (t >= ``steady_from`` x the run's duration, default the
second half). g_k = 1 + 2 sum_{l>=1} rho_l is the statistical inefficiency of those residuals
(initial positive sequence of their autocorrelation rho_l, g >= 1): correlated samples count
as 1/g independent ones, so that chi^2 / dof is ~ 1 for a correct model and the standard
errors below are not overconfident. Samples with T <= 0 (T_rot(0) = 0) and the initial sample
(unless initial temperatures are free) carry no weight. A run whose T_rot is 0 throughout (spins
at rest: r_t^m = -1 or mu = 0) instead contributes the model's T_rot/T_tr at every sample,
weighted by 1/(sigma_tr^2 g_tr), so that the theory is held to spins at rest.

Free parameters, by the theory CLI's names, and the coordinates the optimiser sees:

    rtm   r_t^m in [-1, 1]        rtm = sin(u)                 natural coordinate rtm
    mu    mu in [0, inf]          s = 1/(1 + mu) = sin^2(u)    natural coordinate s in [0, 1]
    rn    r_n in [0, 1]           rn = sin^2(u)                natural coordinate rn
    xi0   xi0 > 0                 xi0 = exp(u)                 natural coordinate log xi0
    T0    T_tr(0) > 0             T0 = exp(u)                  natural coordinate log T0
    Trot0 T_rot(0) >= 0           Trot0 = u^2                  natural coordinate Trot0 / T_tr,data(0)

The periodic maps reach the bounds (r_t^m = +-1, r_n = 0 or 1, mu = 0 and mu = inf) at finite
u, where the loss is stationary in u; tanh- or exp-type maps would put them at u = +-inf, out
of reach of a gradient method, with standard errors that blow up on the way. mu = inf is s = 0
(1/(1+mu) is the coordinate in which the paper closure is smooth: <r_t> depends on
c = (1 + r_t^m) s / ((1 - s) K_1)). After the optimiser stops, a bounded coordinate within
``SNAP_DISTANCE`` of a bound is set to the bound if that raises chi^2 by at most ``SNAP_CHI2``
(0.01: a shift of a tenth of a standard deviation, statistically nothing); the estimate is then
reported as the bound (mu = inf) and listed under ``at_bounds``.

Optimiser: optax L-BFGS with zoom line search on chi^2 / M (M weighted samples) in u, inside
one ``jax.lax.while_loop`` (compiled once per problem shape: number of runs, samples per run,
free-parameter layout, closure). It stops when the gradient's max-norm is below ``gtol``, or
the relative decrease of the loss in one iteration is below ``ftol``, or after ``max_iter``.

Uncertainty (Gauss-Newton): with J = d r / d theta the Jacobian of the weighted residuals
r = sqrt(w) (log T^MF - log T_data) in natural coordinates theta, the Fisher matrix is
F = J^T J and cov(theta) = F^{-1} max(1, chi^2 / dof); the factor inflates errors when the
model does not describe the data to within their scatter (dof = sum of 1/g-weighted samples
minus free coordinates). Standard errors of the reported parameters follow by the delta
method (mu: se_s / s^2).

Identifiability: eigen-decomposition of the Fisher matrix in scaled coordinates (the natural
ones above, all of order one). A direction is unidentified if its eigenvalue is below
1e-12 of the largest (numerically singular) or its one-sigma uncertainty sqrt(c / lambda)
exceeds ``UNIDENTIFIED_SE`` = 1 (the data do not confine that combination within the width of
the parameter domain). Each unidentified direction is named: "constant <r_t>" if it keeps
every run's effective tangential restitution fixed to first order (the paper closure's
degeneracy in (r_t^m, mu) for one r_n), or a single parameter if it is (nearly) an axis.
Parameters with a component above 0.05 along an unidentified direction get standard error inf.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._validate import ParameterError, check_range
from .meanfield import MeanFieldParams, get_closure, solve, steady_state, temperature_rates
from .parameters import fields as parameter_fields

__all__ = [
    "PARAMETER_NAMES",
    "RunData",
    "FitResult",
    "Problem",
    "estimate_log_errors",
    "make_problem",
    "fit",
    "load_run",
    "driven_params",
    "theory_curves",
    "trace_counts",
    "synthetic_run",
    "steady_states",
    "save_fit_plot",
    "fit_figure",
]

#: Free-parameter names (those of ``roughgas theory``) and the MeanFieldParams field they set.
PARAMETER_NAMES = ("rtm", "mu", "rn", "xi0", "T0", "Trot0")
#: Free physical parameters: short name -> MeanFieldParams field, from roughgas.parameters.
_FIELDS = parameter_fields("rtm", "mu", "rn", "xi0")
#: Shared across runs by default (one value for all runs); the others get one value per run.
SHARED_BY_DEFAULT = ("rtm", "mu")
#: Natural-coordinate bounds of the bounded parameters.
_BOUNDS = {"rtm": (-1.0, 1.0), "mu": (0.0, 1.0), "rn": (0.0, 1.0), "Trot0": (0.0, math.inf)}

SNAP_DISTANCE = 0.05
SNAP_CHI2 = 0.01
UNIDENTIFIED_SE = 1.0
_SINGULAR = 1e-12
_TINY = 1e-30

_TRACES = {"optimize": 0, "evaluate": 0}


def trace_counts() -> dict:
    """How often the compiled entry points were traced (a second fit of the same shape adds 0)."""
    return dict(_TRACES)


# ---------------------------------------------------------------------------------------------
# Data
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class RunData:
    """One measured run.

    Attributes:
        t: sample times [time], increasing; the theory starts at t[0].
        T_tr, T_rot: measured temperatures [energy] at t.
        params: the run's fixed MF parameters (scalar-field MeanFieldParams).
        sigma_tr, sigma_rot: statistical error of one sample of log T (dimensionless); None:
            estimated from the steady part (``estimate_log_errors``).
        inefficiency_tr, inefficiency_rot: statistical inefficiencies g (>= 1); None: estimated
            together with sigma, 1 when sigma is given.
        name: label (file name) used in reports.
    """

    t: np.ndarray
    T_tr: np.ndarray
    T_rot: np.ndarray
    params: MeanFieldParams
    sigma_tr: float | None = None
    sigma_rot: float | None = None
    inefficiency_tr: float | None = None
    inefficiency_rot: float | None = None
    name: str = "run"

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.T_tr = np.asarray(self.T_tr, dtype=float)
        self.T_rot = np.asarray(self.T_rot, dtype=float)
        if self.t.ndim != 1 or self.t.size < 3 or self.T_tr.shape != self.t.shape or self.T_rot.shape != self.t.shape:
            raise ParameterError(f"run {self.name!r}: t, T_tr, T_rot must be 1D arrays of equal length >= 3")
        if not (np.all(np.isfinite(self.t)) and np.all(np.diff(self.t) > 0)):
            raise ParameterError(f"run {self.name!r}: sample times t must be finite and increasing")
        if not (np.all(np.isfinite(self.T_tr)) and np.all(self.T_tr > 0)):
            raise ParameterError(f"run {self.name!r}: T_tr must be finite and > 0")
        if not (np.all(np.isfinite(self.T_rot)) and np.all(self.T_rot >= 0)):
            raise ParameterError(f"run {self.name!r}: T_rot must be finite and >= 0")
        for nm in ("sigma_tr", "sigma_rot"):
            v = getattr(self, nm)
            if v is not None:
                check_range(nm, v, 0.0, math.inf, low_open=True, high_open=True)


def estimate_log_errors(t, T, steady_from: float = 0.5):
    """(sigma, g): scatter of log T per sample and its statistical inefficiency.

    The steady part is t >= t_0 + steady_from (t_end - t_0). sigma is the standard deviation of
    log T about a least-squares straight line over it (a slow drift is not noise); g =
    1 + 2 sum rho_l over the initial positive sequence of the residuals' autocorrelation
    (Geyer), at least 1. Samples with T <= 0 are ignored. Raises ParameterError with fewer
    than 8 usable steady samples.
    """
    t = np.asarray(t, dtype=float)
    T = np.asarray(T, dtype=float)
    check_range("steady_from", steady_from, 0.0, 1.0, high_open=True)
    sel = (t >= t[0] + steady_from * (t[-1] - t[0])) & (T > 0)
    if sel.sum() < 8:
        raise ParameterError(f"need >= 8 positive samples in the steady part (t >= {t[0] + steady_from * (t[-1] - t[0]):g}) to estimate errors")
    x, y = t[sel], np.log(T[sel])
    coef = np.polyfit(x, y, 1)
    res = y - np.polyval(coef, x)
    n = res.size
    sigma = float(np.sqrt(np.sum(res**2) / (n - 2)))
    if sigma == 0.0:
        return 0.0, 1.0
    var = np.mean(res**2)
    g = 1.0
    for lag in range(1, n // 2):
        rho = float(np.mean(res[:-lag] * res[lag:]) / var)
        if rho <= 0:
            break
        g += 2.0 * rho
    return sigma, max(g, 1.0)


def load_run(path) -> tuple[RunData, object]:
    """(RunData, Scene) from a run directory or a CSV with a scene .toml of the same name.

    The files are read by ``roughgas.output.read_run`` (the run directory's reader, beside its
    writer ``write_run``): a run directory (``roughgas simulate --out DIR``) holds
    temperatures.csv (columns t,T_tr,T_rot,...) and meta.json with the scene under "scene"; a
    CSV ``X.csv`` needs ``X.toml`` beside it. The scene supplies the fixed parameters and
    starting values; the driving is that of N particles with the mean kick removed
    (``driven_params``).
    """
    from .output import read_run

    cols, scene, _meta = read_run(path)
    run = RunData(cols["t"], cols["T_tr"], cols["T_rot"], driven_params(scene), name=str(path))
    return run, scene


def driven_params(scene) -> MeanFieldParams:
    """The scene's MF parameters with the momentum-conserving driving of a simulation of N
    particles: removing the mean kick leaves m xi0^2 (1 - 1/N) of energy input per particle
    and time, i.e. an effective xi0 sqrt(1 - 1/N) (docs/physics.md#driving)."""
    p = scene.meanfield_params
    N = scene.particles.N
    return dataclasses.replace(p, driving_amplitude=p.driving_amplitude * math.sqrt(1.0 - 1.0 / N))


# ---------------------------------------------------------------------------------------------
# Problem: data stacked over runs, free-parameter layout
# ---------------------------------------------------------------------------------------------


class _Data(eqx.Module):
    ts: jnp.ndarray  # (R, S) times from the first sample, padded by repeating the last
    logT: jnp.ndarray  # (R, S, 2) log of the data (0 where masked)
    weights: jnp.ndarray  # (R, S, 2) w = 1/(sigma^2 g), 0 where masked
    base: MeanFieldParams  # fields of shape (R,)
    T0: jnp.ndarray  # (R,) data T_tr at the first sample
    Trot0: jnp.ndarray  # (R,) data T_rot at the first sample
    rest_weights: jnp.ndarray  # (R, S) weights of T_rot/T_tr = 0 for runs whose spins stay at rest


class _Layout(NamedTuple):
    """Static description of the free coordinates: entry j is (name, run) with run -1 for shared."""

    entries: tuple
    n_runs: int
    substeps: int

    def index(self, name):
        """Per run, the coordinate index of ``name`` (a tuple of R ints), or None if fixed."""
        idx = [None] * self.n_runs
        for j, (nm, r) in enumerate(self.entries):
            if nm == name:
                if r < 0:
                    return tuple([j] * self.n_runs)
                idx[r] = j
        return None if idx[0] is None else tuple(idx)

    def labels(self):
        return [nm if r < 0 else f"{nm}[{r}]" for nm, r in self.entries]

    def coordinate_labels(self):
        """Labels of the natural coordinates: 1/(1+mu) for mu, log(xi0), log(T0), Trot0/T0."""
        names = {"mu": "1/(1+mu)", "xi0": "log(xi0)", "T0": "log(T0)", "Trot0": "Trot0/T0"}
        return [names.get(nm, nm) + ("" if r < 0 else f"[{r}]") for nm, r in self.entries]


def _to_natural(name, u):
    if name == "rtm":
        return jnp.sin(u)
    if name in ("mu", "rn"):
        return jnp.sin(u) ** 2
    if name in ("xi0", "T0"):
        return u
    return u**2  # Trot0 / T_tr,data(0)


def _from_natural(name, x):
    if name == "rtm":
        return float(np.arcsin(np.clip(x, -1.0, 1.0)))
    if name in ("mu", "rn"):
        return float(np.arcsin(np.sqrt(np.clip(x, 0.0, 1.0))))
    if name in ("xi0", "T0"):
        return float(x)
    return float(np.sqrt(max(x, 0.0)))


def _assemble(theta, data: _Data, layout: _Layout):
    """(params with (R,) fields, T0 (R,), Trot0 (R,)) from natural coordinates theta."""
    fields = {f.name: getattr(data.base, f.name) for f in dataclasses.fields(MeanFieldParams)}
    for name, field in _FIELDS.items():
        idx = layout.index(name)
        if idx is None:
            continue
        x = theta[jnp.asarray(idx)]
        if name == "mu":
            x = (1.0 - x) / (x + _TINY)  # s = 1/(1+mu); s = 0 is mu = 1e30, i.e. inf to the theory
        elif name == "xi0":
            x = jnp.exp(x)
        fields[field] = x
    T0, Trot0 = data.T0, data.Trot0
    idx = layout.index("T0")
    if idx is not None:
        T0 = jnp.exp(theta[jnp.asarray(idx)])
    idx = layout.index("Trot0")
    if idx is not None:
        Trot0 = theta[jnp.asarray(idx)] * data.T0
    return MeanFieldParams(**fields), T0, Trot0


def _vector_field(y, params, closure):
    """d/dt of y = (log T_tr, rho = T_rot / T_tr), as in meanfield.solve."""
    T_tr = jnp.exp(y[0])
    rho = y[1]
    f_tr, f_rot = temperature_rates(params, T_tr, rho * T_tr, closure)
    return jnp.stack([f_tr / T_tr, (f_rot - rho * f_tr) / T_tr])


def _integrate_rk4(params, ts, T0, Trot0, closure, substeps):
    """y = (log T_tr, T_rot/T_tr) at ts (from y(ts[0])): classical RK4, ``substeps`` equal steps
    per sample interval, as a ``lax.scan`` (cheap to compile and to differentiate)."""
    y0 = jnp.stack([jnp.log(T0), Trot0 / T0])

    def interval(y, dt):
        h = dt / substeps

        def step(y, _):
            k1 = _vector_field(y, params, closure)
            k2 = _vector_field(y + 0.5 * h * k1, params, closure)
            k3 = _vector_field(y + 0.5 * h * k2, params, closure)
            k4 = _vector_field(y + h * k3, params, closure)
            return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), None

        y, _ = jax.lax.scan(step, y, None, length=substeps)
        return y, y

    _, ys = jax.lax.scan(interval, y0, jnp.diff(ts))
    return jnp.concatenate([y0[None], ys])


def _model_log_T(theta, data: _Data, layout: _Layout, closure, substeps=None):
    """log T^MF at the data times, shape (R, S, 2)."""
    params, T0, Trot0 = _assemble(theta, data, layout)
    k = layout.substeps if substeps is None else substeps

    def one(p, ts, a, b):
        y = _integrate_rk4(p, ts, a, b, closure, k)
        return jnp.stack([y[:, 0], y[:, 0] + jnp.log(jnp.maximum(y[:, 1], _TINY))], axis=-1)

    return jax.vmap(one)(params, data.ts, T0, Trot0)


def _residuals(theta, data, layout, closure):
    """Weighted residuals: log T for every weighted sample (R*S*2 entries), then T_rot/T_tr of
    the model for runs whose measured T_rot is identically 0 (R*S entries, zero elsewhere)."""
    log_T = _model_log_T(theta, data, layout, closure)
    r = jnp.sqrt(data.weights) * (log_T - data.logT)
    rho = jnp.exp(log_T[..., 1] - log_T[..., 0])
    return jnp.concatenate([r.reshape(-1), (jnp.sqrt(data.rest_weights) * rho).reshape(-1)])


def _theta_of_u(u, layout):
    return jnp.stack([_to_natural(nm, u[j]) for j, (nm, _) in enumerate(layout.entries)])


@eqx.filter_jit
def _optimize(u0, data, layout, closure, gtol, ftol, max_iter):
    """L-BFGS on chi^2/M in u; returns (u, loss, max|grad|, iterations, reason code)."""
    _TRACES["optimize"] += 1
    m = jnp.maximum(jnp.sum(data.weights > 0) + jnp.sum(data.rest_weights > 0), 1)

    def f(u):
        r = _residuals(_theta_of_u(u, layout), data, layout, closure)
        return jnp.sum(r**2) / m

    opt = optax.lbfgs(linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=30))
    value_and_grad = optax.value_and_grad_from_state(f)

    def cond(carry):
        _, _, it, _, reason = carry
        return (it < max_iter) & (reason == 0)

    def body(carry):
        u, state, it, prev, _ = carry
        value, grad = value_and_grad(u, state=state)
        updates, state = opt.update(grad, state, u, value=value, grad=grad, value_fn=f)
        u_new = optax.apply_updates(u, updates)
        new_value = optax.tree_utils.tree_get(state, "value")
        new_grad = optax.tree_utils.tree_get(state, "grad")
        gnorm = jnp.max(jnp.abs(new_grad))
        rel = jnp.abs(value - new_value) / jnp.maximum(jnp.abs(value), 1e-300)
        reason = jnp.where(gnorm < gtol, 1, jnp.where(rel < ftol, 2, 0))
        return u_new, state, it + 1, new_value, reason

    state = opt.init(u0)
    u, state, it, value, reason = jax.lax.while_loop(cond, body, (u0, state, jnp.asarray(0), jnp.asarray(jnp.inf), jnp.asarray(0)))
    gnorm = jnp.max(jnp.abs(optax.tree_utils.tree_get(state, "grad")))
    reason = jnp.where(reason == 0, 3, reason)
    return u, value * m, gnorm, it, reason


@eqx.filter_jit
def _evaluate(theta, data, layout, closure):
    """At natural coordinates theta: (residuals, J = d residuals / d theta, model T (R, S, 2),
    <r_t> per run, d<r_t>/d theta). One compiled function serves the snapping, the
    Gauss-Newton analysis and the fitted curves."""
    _TRACES["evaluate"] += 1
    r = _residuals(theta, data, layout, closure)
    J = jax.jacrev(_residuals)(theta, data, layout, closure)

    def rt_eff(th):
        params, _, _ = _assemble(th, data, layout)
        return jax.vmap(lambda p: closure.effective_tangential_restitution(p))(params)

    log_T = _model_log_T(theta, data, layout, closure)
    # Step doubling: the RK4 error of log T is ~ (16/15) |y_K - y_2K| (fourth order).
    log_T2 = _model_log_T(theta, data, layout, closure, 2 * layout.substeps)
    mask = data.weights > 0
    err = jnp.max(jnp.where(mask, jnp.abs(log_T - log_T2), 0.0)) * (16.0 / 15.0)
    return r, J, jnp.exp(log_T), rt_eff(theta), jax.jacrev(rt_eff)(theta), err


_residuals_jit = eqx.filter_jit(_residuals)


@eqx.filter_jit
def _chi2_batch(thetas, data, layout, closure):
    return jax.vmap(lambda th: jnp.sum(_residuals(th, data, layout, closure) ** 2))(thetas)


@dataclasses.dataclass
class Problem:
    """A fit problem: stacked data, layout of the free coordinates, closure, starting point.

    ``residuals(theta)`` (weighted residual vector) and ``chi2(theta)`` take natural
    coordinates; ``theta_of_u``/``u0`` give the optimiser's coordinates. Used by ``fit`` and
    by the scipy benchmark (benchmarks/fit/).
    """

    runs: list
    data: _Data
    layout: _Layout
    closure: object
    u0: np.ndarray
    sigmas: list  # per run: (sigma_tr, g_tr, sigma_rot, g_rot)

    def theta_of_u(self, u):
        return np.asarray(_theta_of_u(jnp.asarray(u, dtype=float), self.layout))

    def residuals(self, theta):
        return np.asarray(_residuals_jit(jnp.asarray(theta, dtype=float), self.data, self.layout, self.closure))

    def chi2(self, theta) -> float:
        r = _evaluate(jnp.asarray(theta, dtype=float), self.data, self.layout, self.closure)[0]
        return float(jnp.sum(r**2))

    def chi2_many(self, thetas) -> np.ndarray:
        """chi^2 at each row of ``thetas`` (K, P), one vmapped evaluation (for landscapes)."""
        return np.asarray(_chi2_batch(jnp.asarray(thetas, dtype=float), self.data, self.layout, self.closure))

    @property
    def labels(self):
        return self.layout.labels()

    @property
    def n_weighted(self) -> int:
        return int(np.sum(np.asarray(self.data.weights) > 0))


def _default_substeps(runs) -> int:
    """RK4 steps per sample interval: h lambda <= 0.3 for the largest rate lambda of any run,
    lambda = max(nu(T_max), m xi0^2 / T_min) (the collision frequency bounds the relaxation
    rates, which are nu times coefficients below 1; the driving term dominates at small T).
    At h lambda = 0.3 the RK4 error of log T is ~1e-6 (checked by step doubling after a fit)."""
    from .meanfield import collision_frequency

    k = 2
    for run in runs:
        p = run.params
        lam = max(float(collision_frequency(p, float(np.max(run.T_tr)))),
                  float(p.mass * p.driving_amplitude**2) / float(np.min(run.T_tr)))
        k = max(k, int(math.ceil(float(np.max(np.diff(run.t))) * lam / 0.3)))
    return k


def make_problem(runs, free=SHARED_BY_DEFAULT, closure="paper", shared=None, steady_from=0.5, start=None,
                 substeps=None) -> Problem:
    """Stack runs into a Problem.

    Args:
        runs: RunData or a list of them.
        free: names of the free parameters (``PARAMETER_NAMES``).
        closure: a Closure or its name.
        shared: names shared by all runs (default: those of ``SHARED_BY_DEFAULT`` that are free);
            every other free parameter gets one value per run.
        steady_from: fraction of each run after which it counts as steady (error estimates).
        start: optional starting values, name -> float (shared) or list (per run); default
            each run's own parameters (rtm, mu, rn, xi0) and data (T0, Trot0), pulled inside
            the domain (|rtm| <= 0.9, 0.05 <= 1/(1+mu) <= 0.95, 0.02 <= rn <= 0.98,
            Trot0 >= 0.05 T_tr(0)) so that no coordinate starts at a stationary bound.
        substeps: RK4 steps per sample interval (default ``_default_substeps``).
    """
    if isinstance(runs, RunData):
        runs = [runs]
    runs = list(runs)
    if not runs:
        raise ParameterError("no runs to fit")
    if isinstance(free, str):
        free = [f.strip() for f in free.split(",") if f.strip()]
    free = list(dict.fromkeys(free))
    if not free:
        raise ParameterError("--free names no parameter; allowed: " + ",".join(PARAMETER_NAMES))
    bad = [f for f in free if f not in PARAMETER_NAMES]
    if bad:
        raise ParameterError(f"unknown free parameter(s) {bad}; allowed: {','.join(PARAMETER_NAMES)}")
    closure = get_closure(closure)
    if shared is None:
        shared = [f for f in free if f in SHARED_BY_DEFAULT]
    shared = set(shared)
    bad = shared - set(free)
    if bad:
        raise ParameterError(f"shared parameter(s) {sorted(bad)} are not free")
    if shared & {"T0", "Trot0"}:
        raise ParameterError("initial temperatures T0, Trot0 are per run; they cannot be shared")
    R = len(runs)
    entries = []
    for name in free:
        if name in shared or R == 1:
            entries.append((name, -1))
        else:
            entries.extend((name, r) for r in range(R))
    if substeps is None:
        substeps = _default_substeps(runs)
    check_range("substeps", substeps, 1, 4096)
    layout = _Layout(tuple(entries), R, int(substeps))
    free_initial = bool({"T0", "Trot0"} & set(free))

    S = max(run.t.size for run in runs)
    ts = np.zeros((R, S))
    logT = np.zeros((R, S, 2))
    w = np.zeros((R, S, 2))
    rest = np.zeros((R, S))
    sigmas = []
    for r, run in enumerate(runs):
        n = run.t.size
        ts[r, :n] = run.t - run.t[0]
        ts[r, n:] = ts[r, n - 1]
        st = []
        for k, (T, sig, g) in enumerate(
            [(run.T_tr, run.sigma_tr, run.inefficiency_tr), (run.T_rot, run.sigma_rot, run.inefficiency_rot)]
        ):
            ok = T > 0
            if not free_initial:
                ok[0] = False
            if k == 1 and not ok.any():
                # Spins that stay at rest (r_t^m = -1 or mu = 0) have no log T_rot; the data then
                # say T_rot/T_tr = 0, compared with the model's ratio on an absolute scale: one
                # sample's error of the ratio is taken equal to the relative error of T_tr
                # (sigma_tr, with its inefficiency), its order for a ratio of order one.
                rest[r, 1:n] = 1.0 / (st[0] ** 2 * st[1])
                st.extend([math.nan, 1.0])
                continue
            if sig is None:
                sig, g_est = estimate_log_errors(run.t, T, steady_from)
                g = g_est if g is None else g
                if sig <= 0:
                    raise ParameterError(f"run {run.name!r}: zero scatter in the steady part; give sigma explicitly")
            g = 1.0 if g is None else float(g)
            logT[r, :n, k] = np.where(ok, np.log(np.where(ok, T, 1.0)), 0.0)
            w[r, :n, k] = np.where(ok, 1.0 / (sig**2 * g), 0.0)
            st.extend([float(sig), float(g)])
        sigmas.append(tuple(st))

    def stack(field):
        return np.array([float(np.asarray(getattr(run.params, field))) for run in runs], dtype=float)

    base = MeanFieldParams(**{f.name: stack(f.name) for f in dataclasses.fields(MeanFieldParams)})
    T0 = np.array([run.T_tr[0] for run in runs])
    Trot0 = np.array([run.T_rot[0] for run in runs])
    data = _Data(jnp.asarray(ts), jnp.asarray(logT), jnp.asarray(w), base, jnp.asarray(T0), jnp.asarray(Trot0),
                 jnp.asarray(rest))

    start = dict(start or {})
    u0 = []
    for name, r in entries:
        rr = 0 if r < 0 else r
        if name in start:
            v = start[name]
            v = float(v[rr] if isinstance(v, (list, tuple, np.ndarray)) else v)
        elif name in _FIELDS:
            v = float(np.asarray(getattr(runs[rr].params, _FIELDS[name])))
        elif name == "T0":
            v = float(T0[rr])
        else:
            v = float(Trot0[rr])
        if name == "rtm":
            x = float(np.clip(v, -0.9, 0.9))
        elif name == "mu":
            x = float(np.clip(1.0 / (1.0 + v) if math.isfinite(v) else 0.0, 0.05, 0.95))
        elif name == "rn":
            x = float(np.clip(v, 0.02, 0.98))
        elif name in ("xi0", "T0"):
            check_range(f"starting {name}", v, 0.0, math.inf, low_open=True, high_open=True)
            x = math.log(v)
        else:
            x = max(v, 0.05 * T0[rr]) / T0[rr]
        u0.append(_from_natural(name, x))
    return Problem(runs, data, layout, closure, np.array(u0), sigmas)


# ---------------------------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class FitResult:
    """Outcome of ``fit``.

    Attributes:
        estimates, standard_errors: name -> float (shared) or list of floats (per run); mu may
            be inf (its bound); a standard error is inf along an unidentified direction.
        loss: chi^2 at the estimate (see module doc); chi2_per_dof: chi^2 / dof.
        dof: effective degrees of freedom (sum of 1/g per weighted sample minus coordinates).
        iterations, converged, stop_reason: L-BFGS iterations; True if a tolerance was met;
            "gradient norm", "relative loss change" or "max_iter".
        gradient_norm: max |d(chi^2/M)/du| at the end of the optimiser.
        identifiability: verdict dict (see module doc).
        at_bounds: names of coordinates set to a bound.
        theta, covariance, labels: natural coordinates, their covariance, their labels.
        r_t_eff, r_t_eff_se: per run effective tangential restitution <r_t> and its error.
        rms_log_residual: per run {"T_tr": ..., "T_rot": ...} root mean square of
            log T^MF - log T_data over the weighted samples (the MF discrepancy).
        sigmas: per run (sigma_tr, g_tr, sigma_rot, g_rot) used in the weights.
        wall_s: seconds for the whole fit (including compilation on a first call).
        integration_error, substeps: step-doubling estimate of the RK4 error of log T at the
            estimate, and the RK4 steps per sample interval used.
    """

    estimates: dict
    standard_errors: dict
    loss: float
    chi2_per_dof: float
    dof: float
    iterations: int
    converged: bool
    stop_reason: str
    gradient_norm: float
    identifiability: dict
    at_bounds: list
    theta: np.ndarray
    covariance: np.ndarray
    labels: list
    r_t_eff: list
    r_t_eff_se: list
    rms_log_residual: list
    sigmas: list
    closure: str
    free: list
    wall_s: float
    integration_error: float = 0.0
    substeps: int = 0
    problem: Problem = dataclasses.field(repr=False, default=None)

    def as_dict(self) -> dict:
        """fit.json's content. ``optimizer`` says whether L-BFGS reached a minimum of chi^2;
        ``identifiability`` whether that minimum is a point (identified) or a valley along
        which the data do not distinguish the parameters: the two are separate facts (a
        converged fit can be unidentified). ``coordinates`` are the natural coordinates theta
        (labels such as 1/(1+mu)), their standard errors and covariance; entries involving a
        coordinate with an infinite standard error are inf (diagonal) or null (off-diagonal)."""
        P = len(self.theta)
        se = np.sqrt(np.diag(self.covariance)) if P else np.zeros(0)
        cov = [[None if not math.isfinite(float(self.covariance[i, j])) and i != j else float(self.covariance[i, j])
                for j in range(P)] for i in range(P)]
        return {
            "estimates": self.estimates,
            "standard_errors": self.standard_errors,
            "loss": self.loss,
            "chi2_per_dof": self.chi2_per_dof,
            "dof": self.dof,
            "optimizer": {
                "method": "optax L-BFGS with zoom line search on chi^2 of log T",
                "converged": self.converged,
                "meaning": "converged: a tolerance was met, chi^2 is at a minimum (see identifiability for "
                           "whether that minimum is a single point)",
                "stop_reason": self.stop_reason,
                "iterations": self.iterations,
                "gradient_norm": self.gradient_norm,
            },
            "identifiable": bool(self.identifiability["identifiable"]),
            "identifiability": self.identifiability,
            "at_bounds": self.at_bounds,
            "closure": self.closure,
            "free": self.free,
            "derived": {
                "r_t_eff": self.r_t_eff,
                "r_t_eff_se": self.r_t_eff_se,
                "rms_log_residual": self.rms_log_residual,
                "log_errors": [dict(zip(("sigma_tr", "g_tr", "sigma_rot", "g_rot"), s)) for s in self.sigmas],
            },
            "coordinates": {"labels": self.problem.layout.coordinate_labels() if self.problem else self.labels,
                            "parameters": self.labels, "theta": self.theta, "standard_errors": se,
                            "covariance": cov},
            "integrator": {"method": "RK4", "substeps_per_sample": self.substeps,
                           "max_error_log_T": self.integration_error},
            "wall_s": self.wall_s,
        }

    def curves(self):
        """Fitted theory at the data times: list of (t, T_tr, T_rot) per run."""
        return theory_curves(self.problem, self.theta)


def theory_curves(problem: Problem, theta):
    """MF curves at each run's sample times for natural coordinates theta: [(t, T_tr, T_rot)]."""
    T = np.asarray(_evaluate(jnp.asarray(theta, dtype=float), problem.data, problem.layout, problem.closure)[2])
    out = []
    for r, run in enumerate(problem.runs):
        n = run.t.size
        out.append((run.t, T[r, :n, 0], T[r, :n, 1]))
    return out


_REASONS = {1: "gradient norm", 2: "relative loss change", 3: "max_iter"}


def _describe_direction(v, labels, grad_rt):
    """Name of an unidentified direction v (natural coordinates, unit norm)."""
    comps = {lab: float(c) for lab, c in zip(labels, v)}
    big = np.argmax(np.abs(v))
    if abs(v[big]) > 0.999:
        return f"{labels[big]} alone (the data do not depend on it)", comps
    norms = np.linalg.norm(grad_rt, axis=1)
    if np.all(norms > 0):
        cos = np.abs(grad_rt @ v) / norms
        if np.all(cos < 0.05):
            return "constant <r_t> (every run's effective tangential restitution stays fixed along it)", comps
    return "the combination " + " ".join(f"{c:+.3f} {lab}" for lab, c in comps.items() if abs(c) > 1e-3), comps


def _identifiability(J, grad_rt, labels, interior, inflation):
    """(verdict, covariance, standard errors of theta, standard errors of <r_t>) from J."""
    P = len(labels)
    cov = np.full((P, P), np.nan)
    se_theta = np.full(P, np.inf)
    verdict = {
        "identifiable": True,
        "criterion": f"eigenvalue < {_SINGULAR:g} x largest, or one-sigma uncertainty > {UNIDENTIFIED_SE:g} "
        "along the eigenvector of the Fisher matrix (natural coordinates; coordinates on a bound excluded)",
        "eigenvalues": [],
        "eigenvectors": [],
        "unidentified": [],
    }
    rt_se = np.zeros(grad_rt.shape[0])
    if interior:
        ii = np.asarray(interior)
        Ji = J[:, ii]
        lam, vec = np.linalg.eigh(Ji.T @ Ji)
        lam_max = max(float(lam[-1]), 1e-300)
        sub = [labels[j] for j in interior]
        good = np.zeros(len(interior), bool)
        bad_mask = np.zeros(P, bool)
        for i in range(len(lam)):
            se_dir = math.sqrt(inflation / lam[i]) if lam[i] > 0 else math.inf
            v = vec[:, i]
            verdict["eigenvalues"].append(float(lam[i]))
            verdict["eigenvectors"].append({lab: float(c) for lab, c in zip(sub, v)})
            if lam[i] <= _SINGULAR * lam_max or se_dir > UNIDENTIFIED_SE:
                desc, comps = _describe_direction(v, sub, grad_rt[:, ii])
                verdict["unidentified"].append({"direction": comps, "description": desc, "standard_error": se_dir})
                verdict["identifiable"] = False
                bad_mask[ii[np.abs(v) > 0.05]] = True
            else:
                good[i] = True
        # Covariance on the identified eigen-directions only (a pseudo-inverse of F).
        Vg = vec[:, good]
        cov_i = (Vg / lam[good]) @ Vg.T * inflation
        cov[np.ix_(ii, ii)] = cov_i
        se_theta[ii] = np.sqrt(np.maximum(np.diag(cov_i), 0.0))
        se_theta[bad_mask] = np.inf
        gi = grad_rt[:, ii]
        rt_se = np.sqrt(np.maximum(np.einsum("ri,ij,rj->r", gi, cov_i, gi), 0.0))
    if verdict["identifiable"]:
        verdict["summary"] = "identifiable: every free coordinate off its bounds is constrained by the data"
    else:
        verdict["summary"] = "unidentifiable along " + "; ".join(u["description"] for u in verdict["unidentified"])
    return verdict, cov, se_theta, rt_se


def fit(
    runs,
    free=SHARED_BY_DEFAULT,
    closure="paper",
    *,
    shared=None,
    start=None,
    steady_from: float = 0.5,
    gtol: float = 1e-9,
    ftol: float = 1e-12,
    max_iter: int = 500,
) -> FitResult:
    """Fit the free MF parameters to one or several runs (see the module doc for the method).

    Returns a FitResult. Raises ParameterError on bad input (unknown names, bad data).
    """
    t_start = time.perf_counter()
    check_range("max_iter", max_iter, 1, math.inf, high_open=True)
    substeps = None
    for _attempt in range(4):
        problem = make_problem(runs, free, closure, shared, steady_from, start, substeps)
        u, _, gnorm, iters, reason = _optimize(
            jnp.asarray(problem.u0), problem.data, problem.layout, problem.closure, float(gtol), float(ftol),
            int(max_iter),
        )
        theta = problem.theta_of_u(u)
        integration_error = float(_evaluate(jnp.asarray(theta), problem.data, problem.layout, problem.closure)[5])
        # The integrator's error must be negligible against the data's (1% of the smallest sigma).
        min_sigma = float(np.nanmin([[s[0], s[2]] for s in problem.sigmas]))
        if integration_error <= 0.01 * min_sigma:
            break
        substeps = 2 * problem.layout.substeps
    layout = problem.layout
    labels = layout.labels()
    chi2 = problem.chi2(theta)

    # Snap coordinates that sit (statistically) on a bound onto it.
    at_bounds = []
    for j, (name, _) in enumerate(layout.entries):
        if name not in ("rtm", "mu", "rn"):
            continue
        lo, hi = _BOUNDS[name]
        b = lo if abs(theta[j] - lo) <= abs(theta[j] - hi) else hi
        if abs(theta[j] - b) >= SNAP_DISTANCE:
            continue
        trial = theta.copy()
        trial[j] = b
        c2 = problem.chi2(trial)
        if c2 <= chi2 + SNAP_CHI2:
            theta, chi2 = trial, c2
            at_bounds.append(labels[j])

    out = _evaluate(jnp.asarray(theta), problem.data, layout, problem.closure)
    r, J, _, rt_eff, grad_rt, _ = (np.asarray(x) for x in out)
    chi2 = float(np.sum(r**2))
    w = np.asarray(problem.data.weights)
    g_arr = np.array([(s[1], s[3]) for s in problem.sigmas])  # (R, 2) inefficiencies
    n_eff = float(np.sum((w > 0) / g_arr[:, None, :])) + float(np.sum((np.asarray(problem.data.rest_weights) > 0)
                                                                       / g_arr[:, :1]))
    P = len(labels)
    interior = [j for j in range(P) if labels[j] not in at_bounds]
    dof = max(n_eff - len(interior), 1.0)
    inflation = max(1.0, chi2 / dof)
    verdict, cov, se_theta, rt_se = _identifiability(J, grad_rt, layout.coordinate_labels(), interior, inflation)
    verdict["at_bounds"] = at_bounds
    for j in range(P):
        if j not in interior:
            # On its bound: a one-sided error from the diagonal of the Fisher matrix.
            f_jj = float(J[:, j] @ J[:, j])
            se_theta[j] = math.sqrt(inflation / f_jj) if f_jj > 0 else math.inf

    # One covariance consistent with the standard errors: its diagonal is se_theta^2 (inf along
    # an unidentified direction, the one-sided Fisher value on a bound); off-diagonal entries of
    # such coordinates are undefined (nan), never a finite number beside an infinite error.
    undefined = ~np.isfinite(se_theta) | np.isin(np.arange(P), [j for j in range(P) if j not in interior])
    cov = np.where(undefined[:, None] | undefined[None, :], np.nan, cov)
    cov[np.diag_indices(P)] = se_theta**2

    estimates, errors = {}, {}
    for j, (name, rr) in enumerate(layout.entries):
        x, sx = float(theta[j]), float(se_theta[j])
        if name == "mu":
            val = math.inf if x == 0.0 else (1.0 - x) / x
            err = sx / x**2 if x > 0 else math.inf
        elif name in ("xi0", "T0"):
            val, err = math.exp(x), math.exp(x) * sx
        elif name == "Trot0":
            T0 = float(problem.data.T0[max(rr, 0)])
            val, err = x * T0, sx * T0
        else:
            val, err = x, sx
        if rr < 0:
            estimates[name], errors[name] = val, err
        else:
            estimates.setdefault(name, []).append(val)
            errors.setdefault(name, []).append(err)

    res = r[: w.size].reshape(w.shape)
    rms = []
    for rr_, run in enumerate(problem.runs):
        d = {}
        for k, key in enumerate(("T_tr", "T_rot")):
            m = w[rr_, :, k] > 0
            d[key] = float(np.sqrt(np.mean((res[rr_, m, k] / np.sqrt(w[rr_, m, k])) ** 2))) if m.any() else math.nan
        rms.append(d)

    code = int(reason)
    return FitResult(
        estimates=estimates,
        standard_errors=errors,
        loss=chi2,
        chi2_per_dof=chi2 / dof,
        dof=dof,
        iterations=int(iters),
        converged=code in (1, 2),
        stop_reason=_REASONS[code],
        gradient_norm=float(gnorm),
        identifiability=verdict,
        at_bounds=at_bounds,
        theta=theta,
        covariance=cov,
        labels=labels,
        r_t_eff=[float(x) for x in rt_eff],
        r_t_eff_se=[float(x) for x in rt_se],
        rms_log_residual=rms,
        sigmas=problem.sigmas,
        closure=problem.closure.name,
        free=[nm for nm in dict.fromkeys(nm for nm, _ in layout.entries)],
        wall_s=time.perf_counter() - t_start,
        integration_error=integration_error,
        substeps=layout.substeps,
        problem=problem,
    )


def synthetic_run(params: MeanFieldParams, ts, *, sigma=0.01, seed=0, closure="paper", T_tr0=1.0, T_rot0=0.0, name="synthetic"):
    """A RunData from the MF theory with multiplicative Gaussian noise exp(sigma N(0,1)) per sample.

    The random stream is numpy's default_rng(seed); the first sample (the initial condition)
    is exact. sigma is recorded as the run's known error (g = 1).
    """
    curves = solve(params, np.asarray(ts, float), T_tr0=T_tr0, T_rot0=T_rot0, closure=closure)
    rng = np.random.default_rng(seed)
    T_tr = np.asarray(curves.T_tr) * np.exp(sigma * rng.standard_normal(len(ts)))
    T_rot = np.asarray(curves.T_rot) * np.exp(sigma * rng.standard_normal(len(ts)))
    T_tr[0], T_rot[0] = T_tr0, T_rot0
    return RunData(ts, T_tr, T_rot, params, sigma_tr=sigma, sigma_rot=sigma, inefficiency_tr=1.0,
                   inefficiency_rot=1.0, name=name)



def steady_states(result: FitResult):
    """Per run, the MF steady state (dict) at the fitted parameters."""
    params, _, _ = _assemble(jnp.asarray(result.theta), result.problem.data, result.problem.layout)
    out = []
    for r in range(result.problem.layout.n_runs):
        p = jax.tree_util.tree_map(lambda x: x[r], params)
        out.append(steady_state(p, result.problem.closure).as_dict())
    return out



def fit_figure(result: FitResult, *, title=None):
    """Figure of data (dots) against the fitted theory (lines), T_tr and T_rot against t, log
    scale with plain tick labels (0.9, 1, 1.1; never 1.1x10^0)."""
    from .plotting import plain_log_ticks, plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for r, ((t, T_tr, T_rot), run) in enumerate(zip(result.curves(), result.problem.runs)):
        c = colors[r % len(colors)]
        label = Path(run.name).name
        axes[0].plot(run.t, run.T_tr, ".", ms=2, color=c, alpha=0.6)
        axes[0].plot(t, T_tr, "-", color=c, label=f"{label}: $\\langle r_t \\rangle$ = {result.r_t_eff[r]:.3f}")
        m = run.T_rot > 0
        axes[1].plot(run.t[m], run.T_rot[m], ".", ms=2, color=c, alpha=0.6, label=f"{label}: data")
        axes[1].plot(t[1:], T_rot[1:], "-", color=c, label=f"{label}: MF fit")
    axes[0].set_ylabel(r"$T_{tr}$")
    axes[1].set_ylabel(r"$T_{rot}$")
    for ax in axes:
        ax.set_xlabel("$t$")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.canvas.draw()  # the view limits decide which ticks get labels
    for ax in axes:
        plain_log_ticks(ax.yaxis)
    symbols = {"rtm": "$r_t^m$", "mu": "$\\mu$", "rn": "$r_n$", "xi0": "$\\xi_0$"}
    est = ", ".join(
        f"{symbols.get(k, k)} = {_fmt(v)} $\\pm$ {_fmt(result.standard_errors[k])}"
        for k, v in result.estimates.items() if not isinstance(v, list)
    )
    fig.suptitle(title or f"MF fit ({result.closure} closure): {est}; dots: data, lines: theory", fontsize=9)
    return fig


def save_fit_plot(result: FitResult, path, *, title=None):
    """PNG of ``fit_figure``, written atomically."""
    from .plotting import save_and_close

    return save_and_close(fit_figure(result, title=title), path)


def _fmt(x):
    return "inf" if isinstance(x, float) and math.isinf(x) else f"{x:.4g}"
