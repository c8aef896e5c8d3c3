"""Error processes: one definition each, sampled by the simulator and propagated by the
sensitivity analysis.

Every process is a continuous-time linear model

    dx = F x dt + G dw,    E[dw dw^T] = dt       (G carries sqrt of the spectral density)

with an exact discretization over any step (Van Loan, through
``filterpy.common.van_loan_discretization``), the stationary (or initial) covariance
the simulator draws ``x(0)`` from, and the output row ``H`` that maps the state to the
error value. Chapter 3 of Abbott (1997) uses five kinds:

- random constant (Eq. 3.11, 3.16's theta_o),
- random walk (Eq. 3.9, 3.20: the filter's gyro and compass biases),
- first-order Gauss-Markov (Eq. 3.32, 3.41, 3.43),
- second-order Gauss-Markov (Eq. 3.12-3.13, 3.17-3.18, 3.34-3.35),
- white noise (every measurement noise).

Spectral densities follow Appendix A: ``psd`` is the two-sided spectral density of the
driving white noise ``u`` in the thesis's equations (units: (error unit)^2 / s for first
order and random walk; (error unit / s)^2 / s for second order).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

__all__ = [
    'ErrorProcess',
    'FirstOrderGaussMarkov',
    'RandomConstant',
    'RandomWalk',
    'SecondOrderGaussMarkov',
    'StackedProcess',
    'WhiteNoise',
]


@lru_cache(maxsize=256)
def _discretize_cached(F_bytes: bytes, G_bytes: bytes, n: int, q: int,
                       dt: float) -> tuple[np.ndarray, np.ndarray]:
    # imported here: filterpy's package import pulls in scipy.stats (~1 s), which every
    # `lvnav` command and node start would pay before doing anything
    from filterpy.common import van_loan_discretization

    F = np.frombuffer(F_bytes).reshape(n, n)
    G = np.frombuffer(G_bytes).reshape(n, q)
    Phi, Qd = van_loan_discretization(F, G, dt)
    Qd = 0.5 * (Qd + Qd.T)
    Phi.setflags(write=False)
    Qd.setflags(write=False)
    return Phi, Qd


@dataclass(frozen=True)
class ErrorProcess:
    """A linear error process ``dx = F x dt + G dw`` observed as ``H x``.

    Subclasses set ``F``, ``G``, ``H`` and ``initial_covariance`` in ``__post_init__``.
    """

    F: np.ndarray = field(init=False, repr=False)
    G: np.ndarray = field(init=False, repr=False)
    output_row: np.ndarray = field(init=False, repr=False)
    initial_covariance: np.ndarray = field(init=False, repr=False)

    def _set(self, F, G, H, P0) -> None:
        for name, value in (('F', F), ('G', G), ('output_row', H), ('initial_covariance', P0)):
            arr = np.atleast_2d(np.asarray(value, dtype=float))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def n_states(self) -> int:
        """Number of states of the process."""
        return self.F.shape[0]

    @property
    def noise_covariance_rate(self) -> np.ndarray:
        """``G G^T``: the continuous process-noise covariance per second."""
        return self.G @ self.G.T

    def discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact discrete model over ``dt`` s: ``x_{k+1} = Phi x_k + w_k``, ``w ~ N(0, Qd)``."""
        if not dt > 0:
            raise ValueError(f'discretization step must be > 0 s, got {dt}')
        F = np.ascontiguousarray(self.F)
        G = np.ascontiguousarray(self.G)
        return _discretize_cached(F.tobytes(), G.tobytes(), F.shape[0], G.shape[1], float(dt))

    def stationary_covariance(self) -> np.ndarray:
        """Covariance the process settles to (its ``initial_covariance`` for these kinds)."""
        return np.array(self.initial_covariance)

    def sample(self, rng: np.random.Generator, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """Sample the state at ``times`` (s, increasing): array ``(len(times), n_states)``.

        ``x(t0)`` is drawn from ``initial_covariance``; each step uses the exact
        discretization, so the statistics do not depend on the sampling rate.
        """
        t = np.asarray(times, dtype=float)
        n = self.n_states
        out = np.zeros((t.size, n))
        if t.size == 0:
            return out
        if np.any(np.diff(t) <= 0):
            raise ValueError('sample times must be strictly increasing')
        x = _draw(rng, self.initial_covariance)
        out[0] = x
        dts = np.diff(t)
        unique = np.unique(np.round(dts, 12))
        steps = {float(d): self.discretize(float(d)) for d in unique}
        chol = {d: _chol(Qd) for d, (_, Qd) in steps.items()}
        noise = rng.standard_normal((t.size - 1, n))
        for k, dt in enumerate(np.round(dts, 12)):
            Phi, _ = steps[float(dt)]
            x = Phi @ x + chol[float(dt)] @ noise[k]
            out[k + 1] = x
        return out

    def output(self, states: np.ndarray) -> np.ndarray:
        """The error value ``H x`` for each row of ``states``."""
        return np.asarray(states) @ self.output_row[0]


def _chol(P: np.ndarray) -> np.ndarray:
    """A square root of a PSD matrix (eigen-decomposition: tolerates singular ones)."""
    w, V = np.linalg.eigh(0.5 * (P + P.T))
    return V * np.sqrt(np.clip(w, 0.0, None))


def _draw(rng: np.random.Generator, P: np.ndarray) -> np.ndarray:
    return _chol(P) @ rng.standard_normal(P.shape[0])


@dataclass(frozen=True)
class RandomConstant(ErrorProcess):
    """A constant drawn once: ``x(0) ~ N(0, variance)``, ``dx/dt = 0`` (Eq. 3.11)."""

    variance: float = 0.0

    def __post_init__(self) -> None:
        _check_nonneg('variance', self.variance)
        self._set([[0.0]], [[0.0]], [[1.0]], [[self.variance]])


@dataclass(frozen=True)
class RandomWalk(ErrorProcess):
    """``dx/dt = u``, ``E[u u] = psd delta(t)`` (Eq. 3.9, 3.20); ``x(0) ~ N(0, initial_variance)``.
    """

    psd: float = 0.0
    initial_variance: float = 0.0

    def __post_init__(self) -> None:
        _check_nonneg('psd', self.psd)
        _check_nonneg('initial_variance', self.initial_variance)
        self._set([[0.0]], [[np.sqrt(self.psd)]], [[1.0]], [[self.initial_variance]])


@dataclass(frozen=True)
class FirstOrderGaussMarkov(ErrorProcess):
    """``dx/dt = -x / tau + u`` (Eq. 3.32, 3.41, 3.43); stationary variance ``psd tau / 2``."""

    tau_s: float = 1.0
    psd: float = 0.0

    def __post_init__(self) -> None:
        _check_pos('tau_s', self.tau_s)
        _check_nonneg('psd', self.psd)
        var = self.psd * self.tau_s / 2.0
        self._set([[-1.0 / self.tau_s]], [[np.sqrt(self.psd)]], [[1.0]], [[var]])

    @classmethod
    def from_rms(cls, tau_s: float, rms: float) -> FirstOrderGaussMarkov:
        """The process with stationary RMS ``rms``: ``psd = 2 rms^2 / tau``."""
        return cls(tau_s=tau_s, psd=2.0 * rms**2 / tau_s)

    @property
    def rms(self) -> float:
        """Stationary RMS value."""
        return float(np.sqrt(self.psd * self.tau_s / 2.0))


@dataclass(frozen=True)
class SecondOrderGaussMarkov(ErrorProcess):
    """``x' = y``, ``y' = -beta^2 x - 2 beta y + u`` (Eq. 3.12-3.13, 3.17-3.18, 3.34-3.35).

    State ``[x, y]``; the error is ``x``. Stationary variances: ``psd / (4 beta^3)`` for
    ``x`` and ``psd / (4 beta)`` for ``y``, uncorrelated. The autocorrelation of ``x`` is
    ``sigma^2 exp(-beta |t|)(1 + beta |t|)``.
    """

    beta_1_s: float = 1.0
    psd: float = 0.0

    def __post_init__(self) -> None:
        _check_pos('beta_1_s', self.beta_1_s)
        _check_nonneg('psd', self.psd)
        b = self.beta_1_s
        F = [[0.0, 1.0], [-b * b, -2.0 * b]]
        G = [[0.0], [np.sqrt(self.psd)]]
        P = np.diag([self.psd / (4 * b**3), self.psd / (4 * b)])
        self._set(F, G, [[1.0, 0.0]], P)

    @classmethod
    def from_rms(cls, beta_1_s: float, rms: float) -> SecondOrderGaussMarkov:
        """The process with stationary RMS ``rms``: ``psd = 4 beta^3 rms^2``."""
        return cls(beta_1_s=beta_1_s, psd=4.0 * beta_1_s**3 * rms**2)

    @property
    def rms(self) -> float:
        """Stationary RMS value of ``x``."""
        return float(np.sqrt(self.psd / (4 * self.beta_1_s**3)))


@dataclass(frozen=True)
class WhiteNoise:
    """White measurement noise, RMS ``rms`` per sample taken every ``period_s``.

    Its equivalent spectral density ``rms^2 period_s`` keeps a signal averaged over any
    interval statistically the same: a sample at another period ``dt`` has RMS
    ``rms * sqrt(period_s / dt)`` (used for the gyro, published faster than the filter
    runs). With ``period_s = None`` the RMS holds whatever the rate (GPS, compass fixes).
    """

    rms: float
    period_s: float | None = None

    def __post_init__(self) -> None:
        _check_nonneg('rms', self.rms)
        if self.period_s is not None:
            _check_pos('period_s', self.period_s)

    n_states = 0

    def rms_at(self, dt: float | None = None) -> float:
        """RMS of one sample taken every ``dt`` seconds."""
        if self.period_s is None or dt is None:
            return float(self.rms)
        return float(self.rms * np.sqrt(self.period_s / dt))

    def variance_at(self, dt: float | None = None) -> float:
        """Variance of one sample taken every ``dt`` seconds (an R or Psi entry)."""
        return self.rms_at(dt) ** 2

    def sample(self, rng: np.random.Generator, n: int, dt: float | None = None) -> np.ndarray:
        """``n`` independent samples taken every ``dt`` seconds."""
        return rng.normal(0.0, self.rms_at(dt), size=n)


@dataclass(frozen=True)
class StackedProcess(ErrorProcess):
    """Several processes side by side (block-diagonal); the output is their sum."""

    parts: tuple[ErrorProcess, ...] = ()

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError('StackedProcess needs at least one part')
        n = sum(p.n_states for p in self.parts)
        q = sum(p.G.shape[1] for p in self.parts)
        F = np.zeros((n, n))
        G = np.zeros((n, q))
        P = np.zeros((n, n))
        H = np.zeros((1, n))
        i = j = 0
        for p in self.parts:
            m, r = p.n_states, p.G.shape[1]
            F[i:i + m, i:i + m] = p.F
            G[i:i + m, j:j + r] = p.G
            P[i:i + m, i:i + m] = p.initial_covariance
            H[0, i:i + m] = p.output_row[0]
            i += m
            j += r
        self._set(F, G, H, P)

    def slices(self) -> list[slice]:
        """The state slice of each part, in order."""
        out, i = [], 0
        for p in self.parts:
            out.append(slice(i, i + p.n_states))
            i += p.n_states
        return out


def _check_nonneg(name: str, value: float) -> None:
    if not np.isfinite(value) or value < 0:
        raise ValueError(f'{name} must be finite and >= 0, got {value!r}')


def _check_pos(name: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')
