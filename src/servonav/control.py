"""Control laws of the servo task (thesis Eq. 2.16-2.20) and degree-of-freedom selection.

All laws use the interaction matrix at the desired feature, computed once (Eq. 2.19, the thesis'
choice): ``H = Lᵀ L`` is a constant 6x6 (or k x k), so an iteration costs one ``Lᵀ e`` product.

* ``gauss-newton``: ``u = -λ H⁻¹ Lᵀ e = -λ L⁺ e``;
* ``levenberg-marquardt``: ``u = -λ (H + μ diag H)⁻¹ Lᵀ e``;
* ``gradient``: ``u = -λ Lᵀ e / ‖H‖₂`` (steepest descent with the step normalised by the largest
  eigenvalue of H, so that λ = 1 is stable whatever the image size or texture contrast).

Pixels that are valid at the desired pose but not in the current image are removed from both
``Lᵀ e`` and ``H`` (``H_S = H - L_oᵀ L_o``): the least-squares problem is solved on the common support.

Robust M-estimation (``robust="huber"|"tukey"``, beyond the thesis): iteratively reweighted least
squares, one reweighting per servo iteration. Per-pixel weights ``w = ψ(r/σ)/(r/σ)`` of the current
residuals ``r = e`` with the robust scale ``σ = 1.4826 MAD`` (median of ``|e|`` on the common support),
then ``u = -λ (Lᵀ W L)⁻¹ Lᵀ W e`` (LM and gradient likewise on ``H_w = Lᵀ W L``). ``L`` stays the
interaction matrix at the desired image; the distinct products ``L_i L_j`` of its columns are stored
once as a (k(k+1)/2, N) float32 array ``P`` so that ``H_w = P w`` is one matvec (21 rows at 6 DoF).
Pixels where the world differs from the model (a changed building, an occluder) get small (Huber) or
zero (Tukey) weights instead of pulling the camera towards a false minimum.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

DOF_NAMES = ("vx", "vy", "vz", "wx", "wy", "wz")
LAWS = ("gauss-newton", "levenberg-marquardt", "gradient")
ROBUST = ("none", "huber", "tukey")
#: Tuning constants (95 % efficiency under Gaussian noise), in units of the robust scale σ.
ROBUST_C = {"huber": 1.345, "tukey": 4.685}
_DOF_PRESETS = {1: ("vx",), 2: ("vx", "vy"), 3: ("vx", "vy", "vz"), 4: ("vx", "vy", "vz", "wz"),
                6: DOF_NAMES}


class SingularTask(RuntimeError):
    """The interaction matrix is (numerically) singular: a textureless view or a degenerate DoF set."""


def dof_indices(dof: int | str | Sequence[str]) -> tuple[int, ...]:
    """Sorted indices of the controlled DoF in the camera-frame twist ``(vx, vy, vz, wx, wy, wz)``
    (0..5), from a count (2 = vx vy; 4 = vx vy vz wz; 6 = all; see ``_DOF_PRESETS``) or names."""
    if isinstance(dof, (int, np.integer)) and not isinstance(dof, bool):
        if int(dof) not in _DOF_PRESETS:
            raise ValueError(f"dof must be one of {sorted(_DOF_PRESETS)} or a list of names, got {dof}")
        names = _DOF_PRESETS[int(dof)]
    elif isinstance(dof, str):
        names = tuple(n.strip() for n in dof.replace(",", " ").split())
    else:
        names = tuple(dof)
    bad = [n for n in names if n not in DOF_NAMES]
    if bad or not names:
        raise ValueError(f"unknown DoF name(s) {bad or names}; expected a subset of {', '.join(DOF_NAMES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"repeated DoF names in {list(names)}")
    return tuple(sorted(DOF_NAMES.index(n) for n in names))


class VelocityLaw(Protocol):
    """What the positioning-task loop asks of a control law: ``velocity(e, valid)`` -> twist ``(6,)``
    (camera frame, m/s and rad/s; zeros on uncontrolled DoF) from the error ``e`` ``(N,)`` float32 and
    the valid pixels ``valid`` ``(N,)`` bool (None: the whole support); ``n_support``, the number of
    pixels of the desired support; ``set_mu(mu)``, the Levenberg–Marquardt damping schedule.
    :class:`ControlLaw` implements it; :class:`LawWrapper` subclasses change its command."""

    n_support: int

    def velocity(self, e: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray: ...

    def set_mu(self, mu: float) -> None: ...


class LawWrapper:
    """A :class:`VelocityLaw` around another (``base``): forwards ``n_support``, ``set_mu`` and, unless
    a subclass overrides it, ``velocity``."""

    def __init__(self, base: VelocityLaw) -> None:
        self.base = base
        self.n_support = base.n_support

    def velocity(self, e: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """The base law's camera-frame twist (6,) [m/s, rad/s] for the error ``e`` (N,)."""
        return self.base.velocity(e, valid)

    def set_mu(self, mu: float) -> None:
        """The base law's Levenberg-Marquardt damping [dimensionless]."""
        self.base.set_mu(mu)


def normal_equations(L: np.ndarray, support: np.ndarray, dof: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """``(LsT, H)`` of an interaction matrix ``L`` (N, 6) on its ``support`` (N,) bool for the
    controlled ``dof``: the controlled columns transposed (k, N) float32, C order (``Lᵀ e`` is then a
    row-major matvec, 4x faster than ``L.T @ e``), and ``H = Lᵀ L`` over the support (k, k) float64.
    The desired feature's own: a target computes them once per DoF set
    (:meth:`servonav.servo.ServoTarget.normal_equations`)."""
    idx = np.asarray(dof, dtype=int)
    LT = L.T
    if LT.dtype == np.float32 and LT.flags.c_contiguous and np.array_equal(idx, np.arange(len(LT))):
        LsT = LT  # every DoF of a target's (6, N) rows (make_target's layout): those rows, not a copy
    else:
        LsT = np.ascontiguousarray(LT[idx], dtype=np.float32)
    Lv = np.compress(support, LsT, axis=1).T.astype(np.float64)  # = LsT[:, support], 3x faster
    return LsT, Lv.T @ Lv


class ControlLaw:
    """A control law bound to one desired feature: its interaction matrix ``L`` (N, 6) [feature units
    per m or rad of the camera-frame twist] and support (N,) bool.

    ``velocity(e, valid)`` returns the camera-frame twist (6,) [m/s, rad/s; zeros on uncontrolled
    DoF], ``u = -λ (Lᵀ L + damping)⁻¹ Lᵀ e`` restricted to ``dof`` (``gain`` λ [1/s]).
    """

    def __init__(
        self,
        L: np.ndarray,
        support: np.ndarray,
        dof: Sequence[int],
        law: str = "gauss-newton",
        gain: float = 1.0,
        mu: float = 0.01,
        max_condition: float = 1e9,
        robust: str = "none",
        robust_c: float | None = None,
        normal: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        if law not in LAWS:
            raise ValueError(f"unknown control law {law!r}; expected one of {', '.join(LAWS)}")
        if robust not in ROBUST:
            raise ValueError(f"unknown robust estimator {robust!r}; expected one of {', '.join(ROBUST)}")
        self.robust = robust
        self.robust_c = float(robust_c if robust_c is not None else ROBUST_C.get(robust, 1.0))
        self.weights: np.ndarray | None = None  # robust: the last per-pixel weights (N,), for logging
        self.law, self.gain, self.mu = law, float(gain), float(mu)
        self.dof = np.asarray(dof, dtype=int)
        self.support = support
        self.n_support = int(support.sum())
        self.LsT, self.H = normal if normal is not None else normal_equations(L, support, self.dof)
        self._check(self.H, max_condition)
        self.max_condition = max_condition
        self._solver = self._factor(self.H)
        if robust != "none":
            k = len(self.dof)
            iu, ju = np.triu_indices(k)
            self._tri = (iu, ju)
            # P[m] = L_i * L_j for the m-th upper-triangle pair (i, j): H_w = unpack(P @ w).
            self.P = np.ascontiguousarray(self.LsT[iu] * self.LsT[ju], dtype=np.float32)
            self._suppf = support.astype(np.float32)

    @staticmethod
    def _check(H: np.ndarray, max_condition: float) -> None:
        d = np.sqrt(np.clip(np.diag(H), 0.0, None))
        if d.size == 0 or d.min() <= 1e-12 * max(d.max(), 1e-300) or d.max() <= 1e-12:
            raise SingularTask("interaction matrix has a null column (textureless view?)")
        Hn = H / np.outer(d, d)
        cond = np.linalg.cond(Hn)
        if not np.isfinite(cond) or cond > max_condition:
            raise SingularTask(f"interaction matrix is ill-conditioned (cond {cond:.3g})")

    def _factor(self, H: np.ndarray) -> np.ndarray:
        if self.law == "gauss-newton":
            return np.linalg.inv(H)
        if self.law == "levenberg-marquardt":
            return np.linalg.inv(H + self.mu * np.diag(np.diag(H)))
        return np.eye(len(H)) / np.linalg.eigvalsh(H)[-1]

    def set_mu(self, mu: float) -> None:
        """Change the Levenberg-Marquardt damping ``mu`` [dimensionless, relative to diag(LᵀL)] (e.g.
        towards Gauss-Newton once near the goal)."""
        self.mu = float(mu)
        self._solver = self._factor(self.H)

    def velocity(self, e: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Camera-frame twist ``u`` (6,) [m/s, rad/s] for the error ``e`` (N,) [feature units], zero
        outside ``valid`` (N,) bool (default: the support); the rows of lost pixels leave LᵀL."""
        if self.robust != "none":
            return self._robust_velocity(e, valid)
        g = (self.LsT @ e).astype(np.float64)
        solver = self._solver
        if valid is not None:
            lost = self.support & ~valid
            if lost.any():
                Lo = np.compress(lost, self.LsT, axis=1).T.astype(np.float64)
                H = self.H - Lo.T @ Lo
                self._check(H, self.max_condition)
                solver = self._factor(H)
        u = np.zeros(6)
        u[self.dof] = -self.gain * (solver @ g)
        return u

    def _robust_velocity(self, e: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
        """One IRLS step: M-estimator weights of ``e`` (zero outside the common support), weighted law."""
        common = self._suppf if valid is None else (self.support & valid).astype(np.float32)
        n = int(common.sum())
        a = np.abs(e)
        # MAD on the common support without masking: the N - n pixels off it have e = 0 exactly and
        # are the smallest |e|, so the median of the n others is order statistic N - n + n // 2.
        kth = a.size - n + n // 2
        med = float(np.partition(a, kth)[kth]) if n else 0.0
        sigma = 1.4826 * med
        if sigma <= 1e-12:  # (near-)exact match: every residual is an inlier
            w = common
        else:
            cs = np.float32(self.robust_c * sigma)
            if self.robust == "huber":
                w = cs / np.maximum(a, cs)
            else:
                t = a * np.float32(1.0 / cs)
                np.minimum(t, np.float32(1.0), out=t)
                t *= t
                np.subtract(np.float32(1.0), t, out=t)
                w = t * t
            w *= common
        self.weights = w
        g = (self.LsT @ (w * e)).astype(np.float64)
        h = (self.P @ w).astype(np.float64)
        H = np.empty((len(self.dof),) * 2)
        iu, ju = self._tri
        H[iu, ju] = h
        H[ju, iu] = h
        self._check(H, self.max_condition)
        u = np.zeros(6)
        u[self.dof] = -self.gain * (self._factor(H) @ g)
        return u
