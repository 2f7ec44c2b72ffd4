"""Fitness Expectation Maximization (Wierstra et al. 2008; thesis Algorithm 2), batched.

Functional core in evotorch's style: ``fem_init`` -> :class:`FEMState`, ``fem_ask``,
``fem_tell``. Leading dims of the center are independent searches that share nothing but
the batch. ``tell`` is online: the P told samples are processed one after another (a
Python loop of length P over batched tensors), each ranked against the window of the last
``window`` fitnesses (itself included, as PyBrain does) by :func:`window_utility`.

Per sample z with utility u (mean first, then the covariance around the *new* mean, as
PyBrain orders them)::

    x     <- x + forget * u * (z - x)
    Sigma <- (1 - cov_forget * u) Sigma + cov_forget * u * inflation * (z - x)(z - x)^T

Sigma is a convex combination of an SPD matrix and a PSD rank-one term computed as an
exact outer product, so it stays exactly symmetric and positive definite; ``fem_ask``
still repairs it (eigenvalue floor) should rounding ever make the Cholesky fail.
Diagonal mode keeps only the variances and samples with their square root (PyBrain
samples with sigma as a std but updates it as a variance; we don't).

Constant fitness (all ties) gives every sample the same mid utility (see ``shaping``): the
mean random-walks and the covariance widens slowly (std x ~2.2 per 1000 samples with the
defaults) instead of freezing, which is what a Pong policy with zero reward everywhere needs.

Restarts (off by default; ``restart_below`` with ``restart_after``): a search whose window
mean is still below ``restart_below`` once ``restart_after`` samples were told to it since
its (re)start begins again from its start center and covariance. Why a target and not
stagnation: on a noisy RL fitness a converged good search and a stuck one look alike (both
sit at the ``min_std`` floor with a flat window), and CMA-ES's stagnation restarts would
throw the good ones away too; only the level of the fitness tells them apart (CMA-ES's
``ftarget`` plays the same role). The check runs at the end of each ``tell``, per search;
the restarted search keeps its window, so for its first ``window`` samples it is ranked
against its old fitnesses as well (samples below them get utility 0 and move nothing).
``restart_after`` >= ``window``, so the window a check reads holds only the current
search's fitnesses. Restarts draw nothing: the other searches of a batch are unchanged.

Defaults (tuned; PyBrain's window 50, forget 0.1, top 0.5, inflation 1.2 collapse
prematurely in 10-D: 0 of 5 seeds reach 1e-6 on the sphere). The fix is a covariance
learning rate (``cov_forget`` 0.035) well below the mean's (``forget`` 0.25): the mean may
follow good samples quickly while the covariance, which every high-utility sample shrinks
by about (1 - forget u)^2, forgets slowly; ``inflation`` 1.4 (PyBrain hard-codes 1.2) then
balances that shrinkage. Measured from U[-5, 5]^10, cov 4I, popsize 1: the center reaches
f < 1e-6 on the 10-D sphere in 3547 evaluations (median, max 3805, 100 of 100 seeds), on a
rotated ellipsoid of condition 100 in 4196 (median, max 4481, 50 of 50). Larger
``cov_forget`` is faster when it works but falls off a cliff (0.05: 1 in 100 seeds stalls).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from torch_sfa.errors import ArgumentError

from .base import SearchOptimizer, check_told
from .shaping import _check_top_fraction, _cumulative_table, _tied_utility

__all__ = ["FEMState", "fem_init", "fem_ask", "fem_tell", "DEFAULTS", "PYBRAIN"]

DEFAULTS = dict(window=50, forget=0.25, cov_forget=0.035, top_fraction=0.5, inflation=1.4, warmup=2)
"""Our defaults (see the module docstring)."""
PYBRAIN = dict(window=50, forget=0.1, cov_forget=0.1, top_fraction=0.5, inflation=1.2, warmup=50)
"""A faithful setting of PyBrain's FEM (no update until the window is full)."""


class FEMState(NamedTuple):
    """State of a batch of FEM searches; all fields are tensors.

    Attributes:
        center: ``(..., d)`` the means of the search distributions.
        cov: ``(..., d, d)`` their covariances (diagonal mode: only the diagonal is nonzero).
        window: ``(..., N)`` the last N fitnesses, a ring buffer.
        count: ``()`` int64 fitnesses told so far (the window holds min(count, N)).
        forget: ``()`` the mean's learning rate.
        cov_forget: ``()`` the covariance's learning rate.
        top_fraction: ``()`` the share of the window with positive utility.
        inflation: ``()`` the factor on the rank-one covariance term.
        warmup: ``()`` int64: no update before this many fitnesses were told.
        min_std: ``()`` the lower bound on the RMS std (0: none).
        diagonal: ``()`` bool, diagonal mode.
        age: ``(...)`` int64 samples told to each search since its (re)start.
        restarts: ``(...)`` int64 restarts of each search.
        start_center: ``(..., d)`` where a restarted search begins again.
        start_cov: ``(..., d, d)`` the covariance it begins with.
        restart_below: ``()`` the window mean a search must reach (-inf: no restarts).
        restart_after: ``()`` int64 samples a search gets to reach it (0: no restarts).
    """

    center: Tensor  # (..., d)
    cov: Tensor  # (..., d, d); diagonal mode: only the diagonal is nonzero
    window: Tensor  # (..., N) last N fitnesses, ring buffer
    count: Tensor  # () int64: fitnesses told so far (fill = min(count, N))
    forget: Tensor  # () mean learning rate
    cov_forget: Tensor  # () covariance learning rate
    top_fraction: Tensor  # ()
    inflation: Tensor  # () factor on the rank-one covariance term
    warmup: Tensor  # () int64: no update before this many fitnesses were told
    min_std: Tensor  # () lower bound on the RMS std (0: none)
    diagonal: Tensor  # () bool
    age: Tensor  # (...) int64: samples told since the search's (re)start
    restarts: Tensor  # (...) int64
    start_center: Tensor  # (..., d)
    start_cov: Tensor  # (..., d, d)
    restart_below: Tensor  # () window mean to reach (-inf: off)
    restart_after: Tensor  # () int64 samples to reach it in (0: off)


#: fields added after the first release: a saved state without them gets them from the
#: search it is loaded into (no restarts were possible before)
ADDED_FIELDS = ("age", "restarts", "start_center", "start_cov", "restart_below", "restart_after")


def fem_init(
    center: Tensor,
    cov: Tensor | None = None,
    std: float | Tensor | None = None,
    *,
    window: int = DEFAULTS["window"],
    forget: float = DEFAULTS["forget"],
    cov_forget: float | None = DEFAULTS["cov_forget"],
    top_fraction: float = DEFAULTS["top_fraction"],
    inflation: float = DEFAULTS["inflation"],
    warmup: int = DEFAULTS["warmup"],
    diagonal: bool = False,
    min_std: float | None = None,
    restart_below: float | None = None,
    restart_after: int | None = None,
) -> FEMState:
    """Start searches at ``center`` (..., d) with covariance ``cov`` or isotropic ``std``.

    ``cov`` may be (d, d) / (..., d, d), or (d,) / (..., d) variances; ``std`` a scalar or
    (..., d). Neither: std 1. ``cov_forget=None`` uses ``forget``. ``warmup``: fitnesses to
    collect before the first update (ranking needs 2; PyBrain waits for a full window).
    ``min_std`` bounds the RMS standard deviation sqrt(trace(Sigma) / d) from below
    (useful for noisy RL fitness; off by default). ``restart_below`` / ``restart_after``
    (both or neither): restart a search whose window mean is below ``restart_below`` after
    ``restart_after`` samples (module docstring). The state has the center's dtype.

    Args:
        center: ``(..., d)``: leading dims are independent searches.
        cov: the start covariance, ``(d, d)`` / ``(..., d, d)`` or variances ``(d,)`` /
            ``(..., d)``.
        std: the start std, a scalar or ``(..., d)`` (instead of ``cov``).
        window: N, the fitnesses each sample is ranked against.
        forget: the mean's learning rate.
        cov_forget: the covariance's learning rate (None: ``forget``).
        top_fraction: the share of the window that gets positive utility.
        inflation: the factor on the rank-one covariance update.
        warmup: fitnesses told before the first update.
        diagonal: keep only the variances.
        min_std: a lower bound on the RMS std; None: none.
        restart_below: the window mean a search must reach; None: no restarts.
        restart_after: the samples it gets to reach it, an int >= ``window``.

    Returns:
        A `FEMState`.

    Raises:
        torch_sfa.errors.ArgumentError: a bad setting, naming it.
        ValueError: a center that is not finite ``(..., d)``, both ``cov`` and ``std``, or a
            covariance of the wrong shape or not positive definite.
    """
    name = "fem_init"
    center = torch.as_tensor(center)
    if not center.is_floating_point():
        center = center.to(torch.get_default_dtype())
    if center.ndim < 1 or center.shape[-1] < 1:
        raise ValueError(f"{name}: center must have shape (..., d) with d >= 1, got {center.shape}")
    if not torch.isfinite(center).all():
        raise ValueError(f"{name}: center must be finite")
    if int(window) < 2:
        raise ArgumentError(name, "window", window, "must be an int >= 2")
    _check_top_fraction(top_fraction, name)
    cf = forget if cov_forget is None else cov_forget
    for key, val in (("forget", forget), ("cov_forget", cf)):
        if not 0.0 < float(val) < 1.0:
            raise ArgumentError(name, key, val, "must be in (0, 1)")
    if not 2 <= int(warmup):
        raise ArgumentError(name, "warmup", warmup, "must be an int >= 2")
    if not 0.0 < float(inflation) < math.inf:
        raise ArgumentError(name, "inflation", inflation, "must be a finite number > 0")
    if min_std is not None and not 0.0 <= float(min_std) < math.inf:
        raise ArgumentError(name, "min_std", min_std, "must be a finite number >= 0")
    if (restart_below is None) != (restart_after is None):
        given = "restart_below" if restart_after is None else "restart_after"
        missing = "restart_after" if restart_after is None else "restart_below"
        value = restart_below if restart_after is None else restart_after
        raise ArgumentError(name, given, value, f"needs {missing} too (both or neither)")
    if restart_below is not None and not math.isfinite(float(restart_below)):
        raise ArgumentError(name, "restart_below", restart_below, "must be a finite number")
    if restart_after is not None and (
        isinstance(restart_after, bool)
        or int(restart_after) != restart_after
        or int(restart_after) < int(window)
    ):
        why = f"must be an int >= window ({int(window)}): a check reads a whole window"
        raise ArgumentError(name, "restart_after", restart_after, why)
    if cov is not None and std is not None:
        raise ValueError(f"{name}: give cov or std, not both")
    batch, d = center.shape[:-1], center.shape[-1]
    kw = dict(dtype=center.dtype, device=center.device)
    eye = torch.eye(d, **kw)
    if cov is None:
        s = torch.as_tensor(1.0 if std is None else std, **kw)
        if s.ndim == 0:
            s = s.expand(d)
        if s.shape[-1] != d or not ((s > 0) & torch.isfinite(s)).all():
            why = f"must be finite and > 0, a scalar or (..., {d}) (shape {tuple(s.shape)})"
            raise ArgumentError(name, "std", std, why)
        var, info = s**2, torch.finfo(s.dtype)
        if not ((var >= info.tiny) & torch.isfinite(var)).all():
            why = (
                f"must have a variance std**2 representable in {s.dtype} (std between "
                f"{info.tiny**0.5:.3g} and {info.max**0.5:.3g})"
            )
            raise ArgumentError(name, "std", std, why)
        cov = torch.diag_embed(var)
    else:
        cov = torch.as_tensor(cov, **kw)
        if cov.ndim >= 1 and cov.shape[-1] == d and (cov.ndim == 1 or cov.shape[-2:] != (d, d)):
            cov = torch.diag_embed(cov)
        if cov.shape[-2:] != (d, d):
            raise ValueError(f"{name}: cov must be (..., {d}, {d}) or (..., {d}), got {cov.shape}")
        cov = 0.5 * (cov + cov.transpose(-1, -2))
        if torch.linalg.cholesky_ex(cov)[1].any():
            raise ValueError(f"{name}: cov must be symmetric positive definite")
    cov = cov.expand(*batch, d, d).clone()
    if diagonal:
        cov = cov * eye
    t = lambda v: torch.tensor(float(v), **kw)  # noqa: E731
    long = dict(dtype=torch.int64, device=center.device)
    return FEMState(
        center=center.clone(),
        cov=cov.clone(),
        window=torch.zeros(*batch, int(window), **kw),
        count=torch.zeros((), dtype=torch.int64, device=center.device),
        forget=t(forget),
        cov_forget=t(cf),
        top_fraction=t(top_fraction),
        inflation=t(inflation),
        warmup=torch.tensor(int(warmup), dtype=torch.int64, device=center.device),
        min_std=t(0.0 if min_std is None else min_std),
        diagonal=torch.tensor(bool(diagonal), device=center.device),
        age=torch.zeros(batch, **long),
        restarts=torch.zeros(batch, **long),
        start_center=center.clone(),
        start_cov=cov,
        restart_below=t(-math.inf if restart_below is None else restart_below),
        restart_after=torch.tensor(0 if restart_after is None else int(restart_after), **long),
    )


def _factor(state: FEMState) -> Tensor:
    """Lower factor L with L L^T = Sigma (repaired by an eigenvalue floor if needed)."""
    cov = state.cov
    if bool(state.diagonal):
        return torch.diag_embed(torch.diagonal(cov, dim1=-2, dim2=-1).clamp(min=0).sqrt())
    chol, info = torch.linalg.cholesky_ex(cov)
    if info.any():
        vals, vecs = torch.linalg.eigh(0.5 * (cov + cov.transpose(-1, -2)))
        floor = vals.amax(-1, keepdim=True).clamp(min=1e-300) * torch.finfo(cov.dtype).eps * 10
        fixed = (vecs * vals.clamp(min=floor).unsqueeze(-2)) @ vecs.transpose(-1, -2)
        chol = torch.linalg.cholesky(0.5 * (fixed + fixed.transpose(-1, -2)))
    return chol


def fem_ask(
    state: FEMState,
    popsize: int = 1,
    generator: torch.Generator | None = None,
    *,
    noise: Tensor | None = None,
) -> Tensor:
    """Draw ``popsize`` samples (..., P, d) from the current Gaussians.

    ``noise`` (..., P, d) standard normal draws may be given instead of a generator (e.g. to
    reproduce one search of a batch on its own).
    """
    c = state.center
    shape = (*c.shape[:-1], int(popsize), c.shape[-1])
    if noise is None:
        if int(popsize) < 1:
            raise ValueError(f"fem_ask: popsize must be >= 1, got {popsize}")
        noise = torch.randn(shape, generator=generator, dtype=c.dtype, device=c.device)
    elif tuple(noise.shape) != shape:
        raise ValueError(f"fem_ask: noise must have shape {shape}, got {tuple(noise.shape)}")
    return c.unsqueeze(-2) + noise.to(c.dtype) @ _factor(state).transpose(-1, -2)


def fem_tell(state: FEMState, samples: Tensor, fitness: Tensor) -> FEMState:
    """Tell fitnesses (..., P) (higher is better) of ``samples`` (..., P, d), in order."""
    name = "fem_tell"
    c = state.center
    d = c.shape[-1]
    samples, fitness = check_told(name, c, samples, fitness)
    if not torch.isfinite(samples).all():
        raise ValueError(f"{name}: samples must be finite")
    size = state.window.shape[-1]
    slots = torch.arange(size, device=c.device)
    center, cov, window = c, state.cov, state.window.clone()
    count = int(state.count)
    diagonal, warmup = bool(state.diagonal), int(state.warmup)
    eye = torch.eye(d, dtype=c.dtype, device=c.device)
    tables: dict[int, Tensor] = {}
    for j in range(samples.shape[-2]):
        z, f = samples[..., j, :], fitness[..., j]
        window[..., count % size] = f
        count += 1
        valid = slots < min(count, size)
        if count < warmup:
            continue
        n = min(count, size)
        if n not in tables:
            tables[n] = _cumulative_table(n, window, state.top_fraction)
        u = _tied_utility(f, window, valid, tables[n])  # (...)
        a = (state.forget * u).unsqueeze(-1)
        center = center + a * (z - center)
        b = (state.cov_forget * u)[..., None, None]
        v = z - center
        outer = v.unsqueeze(-1) * v.unsqueeze(-2)
        if diagonal:
            outer = outer * eye
        cov = (1 - b) * cov + (b * state.inflation) * outer
    center, cov, age, restarts = _restart_stuck(state, center, cov, window, samples.shape[-2])
    # Step-size floor: min_std, and never below what float precision can resolve (so a
    # converged search keeps a representable, SPD covariance instead of underflowing).
    info = torch.finfo(c.dtype)
    floor = info.eps * center.pow(2).mean(-1).sqrt() + info.tiny**0.25
    floor = torch.maximum(floor, state.min_std)
    rms = torch.diagonal(cov, dim1=-2, dim2=-1).mean(-1).sqrt()
    scale = (floor / rms.clamp(min=info.tiny)).clamp(min=1.0) ** 2
    cov = cov * scale[..., None, None]
    return state._replace(
        center=center,
        cov=cov,
        window=window,
        count=torch.tensor(count, dtype=torch.int64, device=c.device),
        age=age,
        restarts=restarts,
    )


def _restart_stuck(
    state: FEMState, center: Tensor, cov: Tensor, window: Tensor, told: int
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Begin again every search that has had ``restart_after`` samples since its (re)start
    and whose window mean is below ``restart_below`` (the module docstring's rule)."""
    age = state.age + told
    after = int(state.restart_after)
    if after == 0:
        return center, cov, age, state.restarts
    stuck = (age >= after) & (window.mean(-1) < state.restart_below)
    center = torch.where(stuck.unsqueeze(-1), state.start_center, center)
    cov = torch.where(stuck[..., None, None], state.start_cov, cov)
    age = torch.where(stuck, torch.zeros_like(age), age)
    return center, cov, age, state.restarts + stuck.to(torch.int64)


class FEM(SearchOptimizer):
    """Stateful FEM over the functional core, for training loops (higher fitness is better).

    ``center`` (R, d) is R independent searches, (d,) one. The state is kept in float64
    (samples come back in the center's dtype); the generator is part of ``state_dict`` so a
    resumed run continues exactly.

    Args:
        center: the start, ``(R, d)`` or ``(d,)``.
        std: the isotropic start std, a scalar or ``(d,)`` / ``(R, d)``.
        seed: seed of the sampling generator.
        **settings (Any): `fem_init`'s keywords (``window``, ``forget``, ``cov_forget``,
            ``top_fraction``, ``inflation``, ``warmup``, ``diagonal``, ``min_std``,
            ``restart_below``, ``restart_after``; or ``cov`` instead of ``std``); defaults
            in `DEFAULTS`.

    Raises:
        torch_sfa.errors.ArgumentError: a bad setting (std 0, -1 or inf, ...), naming it.

    Examples:
        ```python
        import torch
        from torch_sfa.optim import FEM

        def fitness(x):  # any function of (..., d) points; higher is better
            return -(x - 2).square().sum(-1)

        opt = FEM(torch.zeros(3, 4), std=1.0, seed=0)  # 3 searches in 4-D
        for _ in range(2000):
            samples = opt.ask(1)  # (3, 1, 4)
            opt.tell(samples, fitness(samples))  # (3, 1)
        assert bool((fitness(opt.center) > -1e-3).all())
        ```
    """

    state_type = FEMState
    added_fields = ADDED_FIELDS

    def __init__(
        self, center: Tensor, std: float | Tensor = 1.0, *, seed: int | None = None, **settings
    ) -> None:
        def init(c: Tensor) -> FEMState:
            if "cov" in settings:
                return fem_init(c, settings.pop("cov"), **settings)
            return fem_init(c, std=torch.as_tensor(std, dtype=torch.float64), **settings)

        super().__init__(center, seed, init)

    def _ask(self, popsize: int) -> Tensor:
        return fem_ask(self.state, popsize, self.generator)

    def _tell(self, samples: Tensor, fitness: Tensor) -> FEMState:
        return fem_tell(self.state, samples, fitness)

    @property
    def restarts(self) -> Tensor:
        """``(R,)`` int64 restarts of each search (``()`` for an unbatched center)."""
        r = self.state.restarts
        return r[0] if self.unbatched else r

    def stats(self) -> dict[str, float]:
        """Python floats for logging: step size (RMS std), covariance trace, axis ratio."""
        cov = self.state.cov
        var = torch.diagonal(cov, dim1=-2, dim2=-1)
        step = var.mean(-1).sqrt()
        eig = torch.linalg.eigvalsh(cov).clamp(min=1e-300)
        return {
            "step_size": float(step.mean()),
            "step_size_min": float(step.min()),
            "step_size_max": float(step.max()),
            "cov_trace": float(var.sum(-1).mean()),
            "axis_ratio": float((eig[..., -1] / eig[..., 0]).sqrt().mean()),
            "center_norm": float(self.state.center.norm(dim=-1).mean()),
            "evaluations": float(self.state.count),
            "restarts": float(self.state.restarts.sum()),
        }
