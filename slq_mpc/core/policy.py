"""Time-varying affine feedback policy u = u_ff(t) + K(t) x (eq. 1), ROS-free.

Arrays are stored per node, with linear interpolation between nodes (Sec. II-C)
and the end values held outside ``[times[0], times[-1]]``. Two forms between the nodes
(identical at them): ``affine``, u_ff and K linear (what the solver's rollouts use), and
``tracking``, u = u_nom(t) + K(t) (x - x_nom(t)) with x_nom a cubic spline through the nodes
(u_nom taken as u_ff + K x_nom at the nodes),
which keeps the feedback from fighting the nominal's curvature between nodes
(docs/algorithm.md, "The returned policy").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from slq_mpc.core.errors import PolicyError

POLICY_FORMS = ('affine', 'tracking')


@dataclass(frozen=True)
class Multipliers:
    """Multipliers of the state-only constraints g2 (augmented Lagrangian, docs/algorithm.md):
    ``path`` (N, n2) on a policy's nodes, linear between them [cost / (g s)], and
    ``terminal`` (n2,) of g2 at the final time [cost / g] (the atom of the multiplier
    measure there)."""

    path: np.ndarray
    terminal: np.ndarray

    def __post_init__(self):
        lam, lam_f = np.asarray(self.path, float), np.asarray(self.terminal, float)
        if lam.ndim != 2 or lam_f.shape != (lam.shape[1],):
            raise PolicyError(f'multipliers must be (N, n2) and (n2,), got {lam.shape} and '
                              f'{lam_f.shape}')
        if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(lam_f))):
            raise PolicyError('multipliers contain NaN/Inf')
        for name, a in (('path', lam), ('terminal', lam_f)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)


@dataclass(frozen=True)
class Policy:
    """A feedback-feedforward plan.

    times: (N,) strictly increasing node times [s] (absolute, same clock as the plan stamp)
    x_nom: (N, nx) nominal state;  u_nom: (N, nu) nominal input
    u_ff:  (N, nu) feedforward;    K: (N, nu, nx) feedback gain
    multipliers: those of the state-only constraints g2, ``path`` on the nodes (None: the
    plan has none); a warm start continues from them
    """

    times: np.ndarray
    x_nom: np.ndarray
    u_nom: np.ndarray
    u_ff: np.ndarray
    K: np.ndarray
    multipliers: Multipliers | None = None

    def __post_init__(self):
        t = np.asarray(self.times, float)
        n = t.shape[0] if t.ndim == 1 else -1
        if t.ndim != 1 or n < 2:
            raise PolicyError(f'times must be 1-D with >= 2 nodes, got shape {t.shape}')
        x, u, uff, K = (np.asarray(a, float) for a in (self.x_nom, self.u_nom, self.u_ff, self.K))
        if x.ndim != 2 or x.shape[0] != n:
            raise PolicyError(f'x_nom must be (N={n}, nx), got {x.shape}')
        nx = x.shape[1]
        if u.ndim != 2 or u.shape[0] != n:
            raise PolicyError(f'u_nom must be (N={n}, nu), got {u.shape}')
        nu = u.shape[1]
        if uff.shape != (n, nu):
            raise PolicyError(f'u_ff must be ({n}, {nu}), got {uff.shape}')
        if K.shape != (n, nu, nx):
            raise PolicyError(f'K must be ({n}, {nu}, {nx}), got {K.shape}')
        for name, a in (('times', t), ('x_nom', x), ('u_nom', u), ('u_ff', uff), ('K', K)):
            if not np.all(np.isfinite(a)):
                raise PolicyError(f'{name} contains NaN/Inf')
        if np.any(np.diff(t) <= 0):
            raise PolicyError('times must be strictly increasing')
        if self.multipliers is not None and self.multipliers.path.shape[0] != n:
            raise PolicyError(f'multipliers.path must have N={n} rows, got '
                              f'{self.multipliers.path.shape}')
        for name, a in (('times', t), ('x_nom', x), ('u_nom', u), ('u_ff', uff), ('K', K)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def nx(self) -> int:
        return self.x_nom.shape[1]

    @property
    def nu(self) -> int:
        return self.u_nom.shape[1]

    @property
    def t_start(self) -> float:
        return float(self.times[0])

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    def _locate(self, t: float) -> tuple[int, float]:
        """Index i and weight w with value = (1-w)*a[i] + w*a[i+1]; clamped at the ends."""
        ts = self.times
        if t <= ts[0]:
            return 0, 0.0
        if t >= ts[-1]:
            return len(ts) - 2, 1.0
        i = int(np.searchsorted(ts, t, side='right')) - 1
        return i, (t - ts[i]) / (ts[i + 1] - ts[i])

    def gains(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated (u_ff(t) (nu,), K(t) (nu, nx))."""
        i, w = self._locate(float(t))
        uff = (1 - w) * self.u_ff[i] + w * self.u_ff[i + 1]
        K = (1 - w) * self.K[i] + w * self.K[i + 1]
        return uff, K

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """u = u_ff(t) + K(t) x, linear interpolation between nodes."""
        uff, K = self.gains(t)
        return uff + K @ np.asarray(x, float)

    def tracking(self, t: float, x: np.ndarray) -> np.ndarray:
        """u = v(t) + K(t) (x - x_nom(t)), v = u_ff + K x_nom at the nodes (= u_nom for a
        solver policy): v, K linear between nodes, x_nom the not-a-knot cubic spline through
        them (end values held outside). Equals ``self(t, x)`` at every node."""
        t = float(t)
        i, w = self._locate(t)
        K = (1 - w) * self.K[i] + w * self.K[i + 1]
        v = self.u_at_nominal()
        return (1 - w) * v[i] + w * v[i + 1] + K @ (np.asarray(x, float) - self.x_spline(t))

    def u_at_nominal(self) -> np.ndarray:
        """(N, nu) u_ff + K x_nom at the nodes (u_nom for a solver policy), cached."""
        v = self.__dict__.get('_u_at_nom')
        if v is None:
            v = self.u_ff + np.einsum('kij,kj->ki', self.K, self.x_nom)
            object.__setattr__(self, '_u_at_nom', v)
        return v

    def x_spline(self, t) -> np.ndarray:
        """x_nom(t) on the cubic spline through the nodes, t clamped to the horizon."""
        sp = self.__dict__.get('_spline')
        if sp is None:        # built on first use; False: two nodes, the straight line
            sp = CubicSpline(self.times, self.x_nom, axis=0) if len(self.times) > 2 else False
            object.__setattr__(self, '_spline', sp)
        tc = np.clip(t, self.times[0], self.times[-1])
        if sp is False:
            w = (tc - self.times[0]) / (self.times[1] - self.times[0])
            return np.multiply.outer(1 - w, self.x_nom[0]) + np.multiply.outer(w, self.x_nom[1])
        return sp(tc)

    def evaluate(self, t: float, x: np.ndarray, form: str = 'affine') -> np.ndarray:
        """u(t, x) in ``form`` ('affine': ``self(t, x)``; 'tracking': :meth:`tracking`)."""
        if form == 'tracking':
            return self.tracking(t, x)
        if form == 'affine':
            return self(t, x)
        raise PolicyError(f'policy form must be one of {POLICY_FORMS}, not {form!r}')

    def nominal(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated nominal (x(t), u(t))."""
        i, w = self._locate(float(t))
        return ((1 - w) * self.x_nom[i] + w * self.x_nom[i + 1],
                (1 - w) * self.u_nom[i] + w * self.u_nom[i + 1])

    def shifted(self, t0: float, t_end: float) -> 'Policy':
        """This policy restricted/extended to ``[t0, t_end]`` for a warm start.

        Nodes inside the window are kept, the window ends are added by
        interpolation (held values beyond the old horizon).
        """
        if not t_end > t0:
            raise PolicyError(f'shift window is empty: t0={t0}, t_end={t_end}')
        inner = (self.times > t0) & (self.times < t_end)
        ts = np.concatenate([[t0], self.times[inner], [t_end]])
        idx = np.clip(np.searchsorted(self.times, ts, side='right') - 1, 0, len(self.times) - 2)
        w = np.clip((ts - self.times[idx]) / (self.times[idx + 1] - self.times[idx]), 0.0, 1.0)

        def lerp(a):
            wb = w.reshape((-1,) + (1,) * (a.ndim - 1))
            return (1 - wb) * a[idx] + wb * a[idx + 1]

        lam = self.multipliers
        if lam is not None:
            lam = Multipliers(lerp(lam.path), lam.terminal)
        return Policy(ts, lerp(self.x_nom), lerp(self.u_nom), lerp(self.u_ff), lerp(self.K),
                      lam)

    @staticmethod
    def zero(t0: float, t_end: float, x0: np.ndarray, nu: int) -> 'Policy':
        """The stabilising initial policy of kinematic planning: u = 0 (Sec. II-B)."""
        x0 = np.asarray(x0, float).reshape(-1)
        nx = x0.size
        ts = np.array([t0, t_end], float)
        return Policy(ts, np.tile(x0, (2, 1)), np.zeros((2, nu)), np.zeros((2, nu)),
                      np.zeros((2, nu, nx)))
