"""Nonlinear force laws as data: linear/progressive polynomials, monotone tables, bump stops.

A law maps one scalar (a deflection [m or rad] or a rate [m/s or rad/s]) to one scalar (a
force [N] or a torque [N m]). Laws are data, not Python callables, so that the compiled
kernel (``method="rk4-numba"``) evaluates them itself; the numpy path evaluates them by the
vectorised :meth:`Law.value` here (the oracle of the kernel's ``_law``), and
:meth:`Law.potential` gives the stored energy of a spring law (the integral of its curve from
0), which the energy bookkeeping of ``simulate(energies=True)`` uses.

Every law is packed into one row of a common table (:func:`pack_laws`):
``kind`` (0 polynomial, 1 monotone cubic table, 2 one-sided bump stop), four parameters and
an offset/length into concatenated knot arrays.

References
----------
F. N. Fritsch and R. E. Carlson, Monotone piecewise cubic interpolation, SIAM J. Numer.
Anal. 17 (1980) 238-246 (the slopes are scipy's ``PchipInterpolator``'s, Fritsch-Butland
weighted harmonic means, which satisfy Fritsch-Carlson's monotonicity conditions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.interpolate

from robustmbs._validation import as_finite_array, check_finite, check_nonnegative
from robustmbs.errors import InputError

__all__ = ["BumpStop", "Law", "Linear", "Polynomial", "Tabulated", "as_law", "pack_laws"]

LAW_POLY, LAW_TABLE, LAW_BUMP = 0, 1, 2


class Law:
    """Interface of a scalar force law: ``value(x)``, ``potential(x)``, packed form."""

    kind: int = -1

    def value(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def potential(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def _packed(self) -> tuple[int, tuple[float, float, float, float], np.ndarray, np.ndarray,
                               np.ndarray]:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Polynomial(Law):
    """``F(x) = c1 x + c2 x|x| + c3 x^3`` (odd in x: a symmetric progressive spring or damper).

    Parameters
    ----------
    c1 : float
        Linear coefficient [N/m, N s/m, N m/rad ...].
    c2 : float
        Quadratic coefficient, applied as ``x|x|`` so that the law stays odd [N/m^2 ...].
    c3 : float
        Cubic coefficient [N/m^3 ...]; ``c3 > 0`` is a progressive (hardening) spring.

    Examples
    --------
    >>> law = Polynomial(1000.0, 0.0, 1e6)
    >>> round(float(law.value(np.array(0.01))), 12), round(float(law.potential(np.array(0.01))), 12)
    (11.0, 0.0525)
    """

    c1: float = 0.0
    c2: float = 0.0
    c3: float = 0.0
    kind = LAW_POLY

    def __post_init__(self) -> None:
        for name in ("c1", "c2", "c3"):
            object.__setattr__(self, name, check_finite(f"{name} of a Polynomial law",
                                                        getattr(self, name)))

    def value(self, x):
        x = np.asarray(x, dtype=float)
        return self.c1 * x + self.c2 * x * np.abs(x) + self.c3 * x * x * x

    def potential(self, x):
        x = np.asarray(x, dtype=float)
        return 0.5 * self.c1 * x * x + self.c2 * np.abs(x) ** 3 / 3.0 + 0.25 * self.c3 * x ** 4

    def _packed(self):
        z = np.zeros(0)
        return LAW_POLY, (self.c1, self.c2, self.c3, 0.0), z, z, z


def Linear(coefficient: float) -> Polynomial:
    """A linear law ``F = coefficient x`` (a :class:`Polynomial` with ``c1`` only)."""
    return Polynomial(check_finite("coefficient of a Linear law", coefficient))


@dataclass(frozen=True, eq=False)
class Tabulated(Law):
    """A curve through the points (x_k, F_k), monotone cubic (PCHIP) between them.

    Between knots the curve is the piecewise cubic Hermite interpolant with Fritsch-Carlson
    monotone slopes (it is monotone wherever the data are, no overshoot): the form of a
    measured damper force-velocity curve or a spring force-deflection curve. Outside the
    knots it continues linearly with the end slopes (documented, not extrapolated cubics).
    The curve need not pass through (0, 0); the potential is measured from x = 0.

    Parameters
    ----------
    x : array_like, shape (n,)
        Strictly increasing abscissae (n >= 2) [m, m/s, rad, rad/s].
    y : array_like, shape (n,)
        Values [N or N m].

    Examples
    --------
    >>> law = Tabulated([-1.0, 0.0, 0.5, 1.0], [-800.0, 0.0, 300.0, 500.0])
    >>> [round(float(v), 6) for v in law.value(np.array([0.0, 0.5, 2.0]))]  # end slope 300
    [0.0, 300.0, 800.0]
    """

    x: np.ndarray
    y: np.ndarray
    kind = LAW_TABLE

    def __post_init__(self) -> None:
        x = as_finite_array("x of a Tabulated law", self.x, None)
        y = as_finite_array("y of a Tabulated law", self.y, None)
        if x.ndim != 1 or x.shape != y.shape or x.size < 2:
            raise InputError(
                f"`x` and `y` of a Tabulated law must be 1-D of the same length >= 2, got shapes "
                f"{x.shape} and {y.shape}")
        if np.any(np.diff(x) <= 0):
            raise InputError(f"`x` of a Tabulated law must be strictly increasing, got {x!r}")
        m = scipy.interpolate.PchipInterpolator(x, y).derivative()(x)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "_m", np.asarray(m, dtype=float))
        # potential at the knots, measured from x = 0: exact integrals of the cubics
        h = np.diff(x)
        seg = h * (y[:-1] + y[1:]) / 2 + h * h * (m[:-1] - m[1:]) / 12
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        object.__setattr__(self, "_cum", cum)
        object.__setattr__(self, "_cum0", float(self._integral(np.array(0.0))))

    def _locate(self, x):
        k = np.clip(np.searchsorted(self.x, x, side="right") - 1, 0, self.x.size - 2)
        return k

    def value(self, x):
        x = np.asarray(x, dtype=float)
        X, Y, M = self.x, self.y, self._m
        k = self._locate(x)
        h = X[k + 1] - X[k]
        t = (x - X[k]) / h
        h00, h10 = (1 + 2 * t) * (1 - t) ** 2, t * (1 - t) ** 2
        h01, h11 = t * t * (3 - 2 * t), t * t * (t - 1)
        inner = h00 * Y[k] + h10 * h * M[k] + h01 * Y[k + 1] + h11 * h * M[k + 1]
        lo = Y[0] + M[0] * (x - X[0])
        hi = Y[-1] + M[-1] * (x - X[-1])
        return np.where(x < X[0], lo, np.where(x > X[-1], hi, inner))

    def _integral(self, x):
        """Integral of the curve from x_0 to x (linear pieces outside)."""
        x = np.asarray(x, dtype=float)
        X, Y, M = self.x, self.y, self._m
        k = self._locate(x)
        h = X[k + 1] - X[k]
        t = np.clip((x - X[k]) / h, 0.0, 1.0)
        # integrals of the Hermite basis from 0 to t, times h
        i00 = t - t ** 3 + t ** 4 / 2
        i10 = t ** 2 / 2 - 2 * t ** 3 / 3 + t ** 4 / 4
        i01 = t ** 3 - t ** 4 / 2
        i11 = t ** 4 / 4 - t ** 3 / 3
        inner = self._cum[k] + h * (i00 * Y[k] + i10 * h * M[k] + i01 * Y[k + 1]
                                    + i11 * h * M[k + 1])
        dlo = x - X[0]
        lo = Y[0] * dlo + 0.5 * M[0] * dlo * dlo
        dhi = x - X[-1]
        hi = self._cum[-1] + Y[-1] * dhi + 0.5 * M[-1] * dhi * dhi
        return np.where(x < X[0], lo, np.where(x > X[-1], hi, inner))

    def potential(self, x):
        return self._integral(x) - self._cum0

    def _packed(self):
        return LAW_TABLE, (0.0, 0.0, 0.0, 0.0), self.x, self.y, self._m


@dataclass(frozen=True, eq=False)
class BumpStop(Law):
    """One-sided contact: ``F = -k p^e`` in compression or ``+k p^e`` in extension, else 0.

    The penetration is ``p = max(0, -x - clearance)`` (``side="compression"``: the stop
    pushes the points apart once they have come ``clearance`` closer than at rest) or
    ``p = max(0, x - clearance)`` (``side="extension"``: a rebound stop pulls them back).
    ``exponent = 1`` is a stiff (piecewise linear) stop, ``exponent > 1`` a smooth one
    whose force and stiffness start from zero (Hertz-like for 1.5; better for explicit RK4).
    As the tension of a point-to-point element, positive pulls the points together.

    Parameters
    ----------
    clearance : float
        Free travel before contact, >= 0 [m or rad].
    stiffness : float
        >= 0 [N/m^e or N m/rad^e].
    exponent : float
        >= 1.
    side : {"compression", "extension"}

    Examples
    --------
    >>> stop = BumpStop(0.02, 1e5, 1.0)
    >>> [round(float(v), 9) for v in stop.value(np.array([0.0, -0.03]))]
    [0.0, -1000.0]
    """

    clearance: float = 0.0
    stiffness: float = 0.0
    exponent: float = 1.0
    side: str = "compression"
    kind = LAW_BUMP

    def __post_init__(self) -> None:
        object.__setattr__(self, "clearance", check_nonnegative(
            "clearance of a BumpStop", self.clearance, "m"))
        object.__setattr__(self, "stiffness", check_nonnegative(
            "stiffness of a BumpStop", self.stiffness, "N/m^e"))
        e = check_finite("exponent of a BumpStop", self.exponent)
        if e < 1.0:
            raise InputError(f"`exponent` of a BumpStop must be >= 1, got {self.exponent!r}")
        object.__setattr__(self, "exponent", e)
        if self.side not in ("compression", "extension"):
            raise InputError(
                f"`side` of a BumpStop must be 'compression' or 'extension', got {self.side!r}")

    @property
    def _sign(self) -> float:
        return -1.0 if self.side == "compression" else 1.0

    def value(self, x):
        s = self._sign
        pen = np.maximum(0.0, s * np.asarray(x, dtype=float) - self.clearance)
        return s * self.stiffness * pen ** self.exponent + 0.0  # no -0.0 out of contact

    def potential(self, x):
        s = self._sign
        pen = np.maximum(0.0, s * np.asarray(x, dtype=float) - self.clearance)
        return self.stiffness * pen ** (self.exponent + 1) / (self.exponent + 1)

    def _packed(self):
        z = np.zeros(0)
        return LAW_BUMP, (self._sign, self.clearance, self.stiffness, self.exponent), z, z, z


def as_law(name: str, value) -> Law | None:
    """A :class:`Law` from a law, a number (a linear coefficient) or None."""
    if value is None or isinstance(value, Law):
        return value
    if callable(value):
        raise InputError(
            f"`{name}` must be a force law (Polynomial, Tabulated, BumpStop) or a number; a "
            "Python callable goes to SpringDamper(law=...), the slow escape hatch")
    try:
        return Linear(float(value))
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a force law or a number, got {value!r}") from None


def pack_laws(laws: list[Law]):
    """The kernel's law table: kind (n,), par (n, 4), offset and length (n,), knots x, y, m."""
    n = len(laws)
    kind = np.zeros(n, dtype=np.int64)
    par = np.zeros((n, 4))
    off = np.zeros(n, dtype=np.int64)
    cnt = np.zeros(n, dtype=np.int64)
    xs, ys, ms = [], [], []
    pos = 0
    for k, law in enumerate(laws):
        kd, p, x, y, m = law._packed()
        kind[k], par[k], off[k], cnt[k] = kd, p, pos, x.size
        xs.append(x), ys.append(y), ms.append(m)
        pos += x.size
    cat = (lambda a: np.concatenate(a) if a else np.zeros(0))  # noqa: E731
    return kind, par, off, cnt, cat(xs), cat(ys), cat(ms)


