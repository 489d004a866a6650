"""The ARX model of thesis §3.2 and its recursion kernel.

Its least-squares fit and validation are :mod:`workbench.ident.arx_fit`; the output-error
refinement (ERRATA 3) is :mod:`workbench.ident.arx_output_error`.

Model (Eqs. 3.1-3.2, generalised to any orders and delay)::

    y(k) = -sum_{i=1..na} a_i y(k-i) + sum_{j=1..nb} b_j u(k-nk-j+1)

    G(z) = z^{-nk} (b_1 + b_2 z^{-1} + ... + b_nb z^{-nb+1}) / (1 + a_1 z^{-1} + ... + a_na z^{-na})

With ``na = nb = 2, nk = 1`` this is exactly Eq. (3.1). ``u`` is in V (relative to the driver
offset, see CONTRACTS), ``y`` in µm.

Parameter vector convention (used by :attr:`ARXModel.theta`, :meth:`ARXModel.from_theta`,
:func:`arx_regressors` and the RLS of :mod:`workbench.ident.rls`)::

    phi(k)  = [y(k-1), ..., y(k-na), u(k-nk), ..., u(k-nk-nb+1)]
    theta   = [-a_1, ..., -a_na, b_1, ..., b_nb]
    y(k)    = phi(k)^T theta

This is the ordering of §4.3.2 (Eq. 4.22, ``phi = [y(k-1), y(k-2), u(k-1), u(k-2)]``), so the
thesis's "a" in Eq. (4.22) are the *negated* a of Eq. (3.1). Eq. (3.2) orders the same entries
as ``[b_1, b_2, -a_1, -a_2]``; only the order differs.

Warm-up: the first ``n0 = max(na, nk + nb - 1)`` samples of a record are needed as past
values and yield no regression row. (Eq. 3.4 also stacks a row phi(0), which needs y(-1) and
u(-1); the thesis leaves those unstated, so we drop such rows rather than assume zeros.)

ERRATA 2: Table 3.1 prints a2 = +0.01666 while §4.2.2 uses a2 = -0.01666;
:meth:`ARXModel.table_3_1` defaults to -0.01666 and records the sign in ``source``.
ERRATA 3: Table 3.1 was "manually refined"; :func:`refine_output_error` is the honest
automation (minimise the free-run simulation error, starting from least squares).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from workbench.validation import as_1d_finite, check_int, check_positive

__all__ = ["DT_ARX_S", "ARXModel", "arx_recursion"]

#: Default sampling period of the ARX identification (§3.2: 0.0005 s).
DT_ARX_S = 0.0005


# ----------------------------------------------------------------------------------------------
# kernel
# ----------------------------------------------------------------------------------------------


@njit(cache=True)
def arx_recursion(a, b, nk, u, y_meas, y_past, u_past, simulate, out):  # pragma: no cover
    """Evaluate Eq. (3.2) sample by sample, in the order written.

    ``y_past`` holds [y(-na) .. y(-1)], ``u_past`` holds [u(-m) .. u(-1)] with
    ``m = nk + nb - 1``. If ``simulate`` the model's own past outputs are fed back (free run),
    otherwise the measured ``y_meas`` (one-step-ahead prediction).
    """
    na = a.shape[0]
    nb = b.shape[0]
    m = u_past.shape[0]
    n = u.shape[0]
    for k in range(n):
        acc = 0.0
        for i in range(1, na + 1):
            j = k - i
            if j >= 0:
                yi = out[j] if simulate else y_meas[j]
            else:
                yi = y_past[na + j]
            acc -= a[i - 1] * yi
        for jj in range(1, nb + 1):
            idx = k - nk - jj + 1
            uj = u[idx] if idx >= 0 else u_past[m + idx]
            acc += b[jj - 1] * uj
        out[k] = acc
    return out


# ----------------------------------------------------------------------------------------------
# the model
# ----------------------------------------------------------------------------------------------


def _as_coef_tuple(x: Any, name: str, *, min_len: int) -> tuple[float, ...]:
    arr = np.asarray(x, dtype=np.float64) if np.size(x) else np.zeros(0)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name}: must be one-dimensional, got shape {arr.shape}")
    if arr.size < min_len:
        raise ValueError(f"{name}: needs at least {min_len} coefficients, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class ARXModel:
    """Linear ARX model of the piezo actuator, Eqs. (3.1)-(3.2).

    ``y(k) = -sum_i a_i y(k-i) + sum_j b_j u(k-nk-j+1)``, u in V, y in µm.

    Parameters
    ----------
    a : tuple of float
        Denominator coefficients ``(a_1, ..., a_na)`` (``na >= 0``; ``na = 0`` is an FIR model).
    b : tuple of float
        Numerator coefficients ``(b_1, ..., b_nb)`` in µm/V (``nb >= 1``).
    nk : int
        Input delay in samples, ``nk >= 1`` (Eq. 3.1 has ``nk = 1``).
    dt_s : float
        Sampling period in s (§3.2: 0.0005 s).
    source : str
        Free-text provenance (e.g. which sign of a2 was used for Table 3.1, ERRATA 2). Not part
        of equality.
    """

    a: tuple
    b: tuple
    nk: int = 1
    dt_s: float = DT_ARX_S
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _as_coef_tuple(self.a, "a", min_len=0))
        object.__setattr__(self, "b", _as_coef_tuple(self.b, "b", min_len=1))
        object.__setattr__(self, "nk", check_int(self.nk, "nk", minimum=1))
        object.__setattr__(self, "dt_s", check_positive(self.dt_s, "dt_s"))
        if not isinstance(self.source, str):
            raise ValueError(f"source: must be a string, got {type(self.source).__name__}")

    # -- construction ---------------------------------------------------------------------------

    @classmethod
    def table_3_1(cls, a2_sign: int = -1, dt_s: float = DT_ARX_S) -> ARXModel:
        """The thesis's identified model, Table 3.1, read from the shipped CSV
        (``workbench.reference.load_table("table_3_1_arx")``).

        Parameters
        ----------
        a2_sign : {-1, +1}
            Sign given to ``|a2| = 0.01666``. Default -1: §4.2.2 writes a2 = -0.01666, which
            gives DC gain 1.19 µm/V in line with the Table 2.1 PI model; Table 3.1 prints +
            (DC gain 0.55 µm/V). See ERRATA 2. The sign used is recorded in ``source``.
        dt_s : float
            Sampling period in s (§3.2: 0.0005 s).
        """
        if isinstance(a2_sign, bool) or a2_sign not in (-1, 1):
            raise ValueError(f"a2_sign: must be -1 or +1, got {a2_sign!r}")
        from workbench.reference import load_table

        df = load_table("table_3_1_arx")
        vals = dict(zip(df["parameter"], df["value"].astype(float), strict=True))
        a2 = a2_sign * abs(vals["a2"])
        src = (
            f"thesis Table 3.1 with a2 = {a2:+.5f} (a2_sign={a2_sign:+d}; "
            f"{'§4.2.2 reading, ERRATA 2 default' if a2_sign < 0 else 'as printed in Table 3.1'})"
        )
        return cls(a=(vals["a1"], a2), b=(vals["b1"], vals["b2"]), nk=1, dt_s=dt_s, source=src)

    @classmethod
    def from_theta(
        cls,
        theta: ArrayLike,
        na: int = 2,
        nb: int = 2,
        nk: int = 1,
        dt_s: float = DT_ARX_S,
        source: str = "",
    ) -> ARXModel:
        """Build a model from ``theta = [-a_1..-a_na, b_1..b_nb]`` (the regressor convention).

        With the defaults this maps the AMPC/RLS vector of Eq. (4.22),
        ``[theta_1, theta_2, theta_3, theta_4]`` on ``phi = [y(k-1), y(k-2), u(k-1), u(k-2)]``,
        to Eq. (3.1): ``a_1 = -theta_1, a_2 = -theta_2, b_1 = theta_3, b_2 = theta_4``.
        """
        na = check_int(na, "na", minimum=0)
        nb = check_int(nb, "nb", minimum=1)
        theta = as_1d_finite(theta, "theta")
        if theta.size != na + nb:
            raise ValueError(f"theta: needs na + nb = {na + nb} entries, got {theta.size}")
        return cls(a=tuple(-theta[:na]), b=tuple(theta[na:]), nk=nk, dt_s=dt_s, source=source)

    # -- derived quantities ---------------------------------------------------------------------

    @property
    def na(self) -> int:
        """Denominator order."""
        return len(self.a)

    @property
    def nb(self) -> int:
        """Number of numerator coefficients."""
        return len(self.b)

    @property
    def n_warmup(self) -> int:
        """Samples of past needed before the first regression row: ``max(na, nk + nb - 1)``."""
        return max(self.na, self.nk + self.nb - 1)

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector ``[-a_1..-a_na, b_1..b_nb]`` (regressor convention, module doc)."""
        return np.concatenate([-np.asarray(self.a, dtype=float), np.asarray(self.b, dtype=float)])

    @property
    def dc_gain(self) -> float:
        """Static gain ``G(1) = sum(b) / (1 + sum(a))`` in µm/V (``inf`` for a pole at z = 1)."""
        den = 1.0 + math.fsum(self.a)
        num = math.fsum(self.b)
        if den == 0.0:
            return math.copysign(math.inf, num) if num != 0 else math.nan
        return num / den

    @property
    def poles(self) -> np.ndarray:
        """Roots in z of ``z^na + a_1 z^(na-1) + ... + a_na`` (complex array, length na)."""
        if self.na == 0:
            return np.zeros(0, dtype=complex)
        return np.roots(np.concatenate([[1.0], self.a])).astype(complex)

    @property
    def zeros(self) -> np.ndarray:
        """Finite zeros in z of ``b_1 z^(nb-1) + ... + b_nb`` (complex array)."""
        b = np.trim_zeros(np.asarray(self.b, dtype=float), "f")
        if b.size <= 1:
            return np.zeros(0, dtype=complex)
        return np.roots(b).astype(complex)

    @property
    def is_stable(self) -> bool:
        """True if every pole lies strictly inside the unit circle."""
        return bool(self.na == 0 or np.max(np.abs(self.poles)) < 1.0)

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` in ascending powers of z^-1, for ``scipy.signal.lfilter``/``dlti``.

        ``num = [0]*nk + [b_1..b_nb]``, ``den = [1, a_1..a_na]``.
        """
        num = np.concatenate([np.zeros(self.nk), np.asarray(self.b, dtype=float)])
        den = np.concatenate([[1.0], np.asarray(self.a, dtype=float)])
        return num, den

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for Parquet metadata / JSON)."""
        return {
            "a": list(self.a),
            "b": list(self.b),
            "nk": self.nk,
            "dt_s": self.dt_s,
            "dc_gain_um_per_V": self.dc_gain,
            "source": self.source,
        }

    # -- sequences ------------------------------------------------------------------------------

    def _past(self, y0: ArrayLike | None, u0: ArrayLike | None) -> tuple[np.ndarray, np.ndarray]:
        m = self.nk + self.nb - 1
        if y0 is None:
            yp = np.zeros(self.na)
        else:
            yp = np.asarray(y0, dtype=np.float64).reshape(-1)
            if yp.shape != (self.na,):
                raise ValueError(f"y0: needs na = {self.na} past outputs, got shape {yp.shape}")
            if not np.all(np.isfinite(yp)):
                raise ValueError("y0: must be finite")
        if u0 is None:
            up = np.zeros(m)
        else:
            up = np.asarray(u0, dtype=np.float64).reshape(-1)
            if up.shape != (m,):
                raise ValueError(f"u0: needs nk + nb - 1 = {m} past inputs, got shape {up.shape}")
            if not np.all(np.isfinite(up)):
                raise ValueError("u0: must be finite")
        return yp, up

    def simulate(
        self, u: ArrayLike, y0: ArrayLike | None = None, u0: ArrayLike | None = None
    ) -> np.ndarray:
        """Free-run simulation of Eq. (3.2): the model's own outputs are fed back.

        Evaluated literally, sample by sample, by a numba kernel (agrees with
        ``scipy.signal.lfilter`` to rounding; see the tests).

        Parameters
        ----------
        u : array_like, shape (n,)
            Input in V.
        y0 : array_like, shape (na,), optional
            Outputs before the first sample, oldest first: ``[y(-na), ..., y(-1)]`` in µm.
            Default zeros (at rest).
        u0 : array_like, shape (nk + nb - 1,), optional
            Inputs before the first sample, oldest first. Default zeros.

        Returns
        -------
        ndarray, shape (n,)
            Simulated displacement in µm.
        """
        u = as_1d_finite(u, "u")
        yp, up = self._past(y0, u0)
        out = np.empty_like(u)
        return arx_recursion(
            np.asarray(self.a, dtype=np.float64),
            np.asarray(self.b, dtype=np.float64),
            self.nk,
            u,
            u,  # unused in simulate mode
            yp,
            up,
            True,
            out,
        )

    def predict_one_step(
        self,
        u: ArrayLike,
        y: ArrayLike,
        y0: ArrayLike | None = None,
        u0: ArrayLike | None = None,
    ) -> np.ndarray:
        """One-step-ahead prediction ``y_hat(k) = phi(k)^T theta`` from measured past outputs.

        Parameters
        ----------
        u : array_like, shape (n,)
            Input in V.
        y : array_like, shape (n,)
            Measured output in µm (only ``y(k-1), y(k-2), ...`` enter ``y_hat(k)``).
        y0, u0 : array_like, optional
            Past before the first sample, as in :meth:`simulate`. Default zeros.

        Returns
        -------
        ndarray, shape (n,)
            Predicted displacement in µm.
        """
        u = as_1d_finite(u, "u")
        y = as_1d_finite(y, "y")
        if y.size != u.size:
            raise ValueError(f"y: length {y.size} differs from u's length {u.size}")
        yp, up = self._past(y0, u0)
        out = np.empty_like(u)
        return arx_recursion(
            np.asarray(self.a, dtype=np.float64),
            np.asarray(self.b, dtype=np.float64),
            self.nk,
            u,
            y,
            yp,
            up,
            False,
            out,
        )
