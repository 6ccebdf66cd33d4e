"""Cartesian DMPs: positions and unit quaternions (thesis eqs. 3.2 to 3.7, 5.26, 5.27).

Both transformation systems are written in one form. With the error
coordinates ``y = [x - x_T, e_q]`` (6,), where ``e_q = 2 log(q_T * conj(q))``
is the rotation vector from the current orientation to the goal (3.7), and
the tau-scaled velocities ``z`` (6,)::

    tau dz/dt = -K y - D z + K y_0 s + K f(s) + c_acc
    tau dy/dt = z + c_vel
    tau ds/dt = -alpha_s s

For translation this is eq. 3.5 unchanged (``x - x_T`` only shifts the
origin). For rotation it is eq. 3.6 with the goal-scaling term of the
consistent sign (NOTES erratum 4): the thesis writes ``-K 2log(q_T*q0_bar) s``,
which in these coordinates must be ``+K e_q0 s`` so that, as in translation,
the term cancels ``-K y`` at ``t = 0`` and a new start orientation gives no
acceleration jump. The coupling inputs ``c_acc`` and ``c_vel`` (eq. 5.26,
5.27) enter both blocks with a plus sign in these coordinates; a potential
``U`` thus couples as ``c = -dU/dy`` (the thesis' minus sign in 5.27 belongs
to its own coordinates, NOTES erratum 8).
"""

from __future__ import annotations

import warnings

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.differentiation import derivatives
from lfdia_drake.cdmp.basis import ALPHA_S_DEFAULT, MAX_BASIS, RbfBasis, check_positive, fit_weights_lstsq, fit_weights_lwr
from lfdia_drake.common.errors import InputError, LfdiaWarning
from lfdia_drake.common.values import MAX_DAMPING, MAX_STIFFNESS, gain6
from lfdia_drake.cdmp.rollout import rollout as _rollout
from lfdia_drake.cdmp.state import DmpState, Rollout, angular_velocity  # noqa: F401  (re-exported)

WEIGHT_METHODS = ("lwr", "lstsq")


def _check_pose_series(t, positions, quaternions):
    t = np.asarray(t, dtype=float)
    positions = np.asarray(positions, dtype=float)
    quaternions = np.asarray(quaternions, dtype=float)
    if t.ndim != 1:
        raise InputError(f"t must have shape (n,); got {t.shape}")
    if positions.shape != (len(t), 3):
        raise InputError(f"positions must have shape ({len(t)}, 3); got {positions.shape}")
    if quaternions.shape != (len(t), 4):
        raise InputError(f"quaternions must have shape ({len(t)}, 4) as (w, x, y, z); got {quaternions.shape}")
    for name, arr in (("t", t), ("positions", positions), ("quaternions", quaternions)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr.reshape(len(t), -1)), axis=1))
        if len(bad):
            raise InputError(f"{name} has NaN or inf at sample {bad[0]}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise InputError(f"t must be strictly increasing; sample {int(np.argmax(steps <= 0)) + 1} is not")
    return t, positions, rot.make_continuous(rot.check_unit(quaternions, name="quaternions"))


def _rest_padded(t, y, hold_s):
    """``(t', y', keep)``: y held constant for ``hold_s`` seconds before and
    after, at the median sample step; ``keep`` selects the original samples
    and the trailing hold (the leading one only serves differentiation)."""
    h = float(np.median(np.diff(t)))
    n = int(round(hold_s / h)) if hold_s > 0 else 0
    if n == 0:
        return t, y, np.ones(len(t), dtype=bool)
    steps = h * np.arange(1, n + 1)
    t_pad = np.concatenate([t[0] - steps[::-1], t, t[-1] + steps])
    y_pad = np.concatenate([np.repeat(y[:1], n, axis=0), y, np.repeat(y[-1:], n, axis=0)])
    keep = np.ones(len(t_pad), dtype=bool)
    keep[:n] = False
    return t_pad, y_pad, keep


class CartesianDmp:
    """A fitted Cartesian DMP (positions and unit quaternions).

    Build with :meth:`fit`; reproduce with :meth:`rollout`; save with
    :func:`lfdia_drake.cdmp.json_io.save_cdmp`.

    Attributes
    ----------
    basis : RbfBasis
    weights : (N, 6) forcing weights; columns x, y, z translation, then rotation.
    stiffness, damping : (6,) gains K and D (default ``D = 2 sqrt(K)``).
    tau : float, s. Demonstration duration (default temporal scale).
    p_start, p_goal : (3,) m; q_start, q_goal : (4,) demonstrated start and goal.
    """

    def __init__(self, *, basis, weights, stiffness, damping, tau, p_start, q_start, p_goal, q_goal, info=None):
        self.basis = basis
        self.weights = np.asarray(weights, dtype=float)
        self.stiffness = gain6(stiffness, name="stiffness", positive=True, maximum=MAX_STIFFNESS,
                               limit="MAX_STIFFNESS")
        self.damping = gain6(damping, name="damping", positive=True, maximum=MAX_DAMPING, limit="MAX_DAMPING")
        self.tau = check_positive(tau, name="tau")
        self.p_start = np.asarray(p_start, float).copy()
        self.p_goal = np.asarray(p_goal, float).copy()
        self.q_start = rot.normalize(q_start)
        self.q_goal = rot.normalize(q_goal)
        self.info = dict(info or {})
        if self.weights.shape != (basis.n_basis, 6):
            raise InputError(f"weights must have shape ({basis.n_basis}, 6); got {self.weights.shape}")

    n_basis = property(lambda self: self.basis.n_basis)
    alpha_s = property(lambda self: self.basis.alpha_s)

    @classmethod
    def fit(
        cls, t, positions, quaternions, *, n_basis: int, stiffness, alpha_s: float = ALPHA_S_DEFAULT,
        damping=None, weights_method: str = "lwr", differentiation: str = "savgol",
        rest_padding: float = 0.1, pin_start: bool = False,
    ) -> "CartesianDmp":
        """Learn a CDMP from one demonstrated pose trajectory.

        Parameters
        ----------
        t : (n,) s, strictly increasing (any origin).
        positions : (n, 3) m.
        quaternions : (n, 4) unit (w, x, y, z); sign flips are undone.
        n_basis : number of RBFs N per dimension.
        stiffness : K, scalar, (translation, rotation) pair or (6,); 1/s^2 in
            units of the tau-scaled time.
        alpha_s : canonical decay; 6.9 gives s(tau) = 0.001.
        damping : D, default critical ``2 sqrt(K)``.
        weights_method : "lwr" (locally weighted regression, thesis) or "lstsq".
        differentiation : see :mod:`lfdia_drake.cdmp.differentiation`.
        rest_padding : fraction of tau. A DMP starts and ends at rest, so the
            demonstration is padded with its first pose held before the start
            and its last pose held after the end, each for
            ``rest_padding * tau``. The padding makes the derivatives at the
            ends interior estimates, and the samples after the end enter the
            regression: beyond ``t = tau`` the last basis function alone drives
            the forcing term (for ``s < c_N``), and without rest samples its
            weight carries the differentiation noise of the final samples,
            amplified by ``tau^2 / K``, so the motion wanders after ``tau``
            (measured: 12 cm at N = 60 on the shipped 30 s example; 2 mm
            with padding). 0 disables it: the thesis' Table B.4 fit has no
            padding (NOTES erratum 11; ``weights_method="lstsq"``,
            ``differentiation="backward"``), and since that demonstration
            still moves at 0.05 m/s at T, the trailing hold changes how the
            motion ends (about 2.9 s later to 1 mm without goal attraction).
        pin_start : with ``weights_method="lstsq"``, fit the forcing at the
            first sample exactly (:func:`~lfdia_drake.cdmp.basis.fit_weights_lstsq`),
            so the reproduction starts with the demonstrated acceleration. Off by
            default: it treats a symptom of too few basis functions. At N = 5 (Table
            B.5's ``sigma T`` for the shipped 4.5 s final reach after release) the
            first basis function carries mid-motion forcing into the start and the
            reach comes 13 mm back towards the part it released; pinned it does not
            dip, but tracking suffers elsewhere (largest deviation 41 -> 83 mm,
            first reach 14 -> 47 mm). The cure is enough basis functions
            (:func:`lfdia_drake.mtm.skills.phase_basis_floor`, 22, the task
            learner's default): the reach then keeps within 2.1 mm of the
            demonstration and comes back towards the part by 0.02 mm, within
            the demonstration's 0.5 mm noise; pinned, 0.16 mm (the pin fits the
            start's differentiation noise exactly), so it stays off (issue 13).
        """
        if isinstance(n_basis, (int, np.integer)) and n_basis > MAX_BASIS:
            raise InputError(f"n_basis = {int(n_basis)} exceeds the cap of {MAX_BASIS} basis functions per "
                             f"dimension (cdmp.basis.MAX_BASIS); use fewer")
        t, positions, quaternions = _check_pose_series(t, positions, quaternions)
        basis = RbfBasis(n_basis, alpha_s=alpha_s)
        if len(t) < max(4, 2):
            raise InputError(f"need at least 4 samples to fit a CDMP; got {len(t)}")
        if weights_method not in WEIGHT_METHODS:
            raise InputError(f"weights_method must be one of {WEIGHT_METHODS}; got {weights_method!r}")
        K = gain6(stiffness, name="stiffness", positive=True, maximum=MAX_STIFFNESS, limit="MAX_STIFFNESS")
        D = 2.0 * np.sqrt(K) if damping is None else gain6(damping, name="damping", positive=True,
                                                           maximum=MAX_DAMPING, limit="MAX_DAMPING")
        tau = float(t[-1] - t[0])
        p_goal, q_goal = positions[-1], quaternions[-1]
        y = np.hstack([positions - p_goal, rot.orientation_error(q_goal, quaternions)])
        if np.max(np.linalg.norm(y[:, 3:], axis=1)) > 0.95 * np.pi:
            warnings.warn("demonstration rotates close to 180 deg away from its goal; the "
                          "orientation error is ill-defined there", LfdiaWarning, stacklevel=2)
        t_fit, y_fit, keep = _rest_padded(t, y, rest_padding * tau)
        dy, ddy = derivatives(t_fit, y_fit, method=differentiation)
        t_fit, y_fit, dy, ddy = t_fit[keep], y_fit[keep], dy[keep], ddy[keep]
        s = np.exp(-basis.alpha_s * (t_fit - t[0]) / tau)
        f_target = (tau * tau * ddy + D * tau * dy) / K + y_fit - np.outer(s, y[0])
        weights = (fit_weights_lstsq(basis, s, f_target, pin_first=bool(pin_start)) if weights_method == "lstsq"
                   else fit_weights_lwr(basis, s, f_target))
        info = {"weights_method": weights_method, "differentiation": differentiation,
                "rest_padding": float(rest_padding), "pin_start": bool(pin_start), "n_samples": int(len(t)), "t0": float(t[0])}
        return cls(basis=basis, weights=weights, stiffness=K, damping=D, tau=tau, p_start=positions[0],
                   q_start=quaternions[0], p_goal=p_goal, q_goal=q_goal, info=info)

    def forcing(self, s) -> np.ndarray:
        """Forcing term ``f(s)`` (m, 6) for phases ``s`` (m,)."""
        return self.basis.evaluate(np.atleast_1d(np.asarray(s, dtype=float)), self.weights)

    def rollout(self, *, dt, tau=None, p_start=None, q_start=None, p_goal=None, q_goal=None,
                duration=None, coupling=None, method: str = "rk4") -> Rollout:
        """Reproduce the motion; see :func:`lfdia_drake.cdmp.rollout.rollout`."""
        return _rollout(self, dt=dt, tau=tau, p_start=p_start, q_start=q_start, p_goal=p_goal,
                       q_goal=q_goal, duration=duration, coupling=coupling, method=method)

    def initial_error(self, p_start, q_start, p_goal, q_goal) -> np.ndarray:
        """``y_0 = [p_start - p_goal, 2 log(q_goal * conj(q_start))]`` (6,)."""
        return np.concatenate([p_start - p_goal, rot.orientation_error(q_goal, q_start)])

    def acceleration(self, y, z, s, y0, c_acc=None) -> np.ndarray:
        """``tau dz/dt`` (6,) of the transformation systems at one instant."""
        K, D = self.stiffness, self.damping
        a = -K * y - D * z + K * (y0 * s + self.forcing(s)[0])
        return a if c_acc is None else a + c_acc
