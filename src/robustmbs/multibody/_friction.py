"""Coulomb friction in revolute and prismatic joints, driven by the joints' reactions.

A non-ideal joint of the paper's section 3 (ii): "for non-ideal joints the friction
coefficients can also be uncertain". :class:`JointFriction` is declared like a force element
(``model.add_force(JointFriction(joint, mu, ...))``); its coefficient ``mu`` is a per-sample
parameter (``Parameters.friction["mu"]``, shape (n_samples, n_friction), set with
``params.set_element(name, mu=...)``). The bound model evaluates it with
:class:`FrictionSolver` inside ``BoundModel.accelerations``, because the friction depends on
the normal reaction, which depends on the accelerations, which depend on the friction.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robustmbs.errors import InputError
from robustmbs.multibody._elements import ForceElement, Joint, Prismatic, Revolute
from robustmbs.multibody._rotations import cross

__all__ = [
    "FRICTION_MAX_ITER",
    "FRICTION_RTOL",
    "FrictionSolver",
    "JointFriction",
    "friction_problems",
]

#: Relative tolerance of the fixed-point iteration on the normal reactions: the iteration
#: stops when no normal force changes by more than this fraction of the largest one.
FRICTION_RTOL: float = 1e-12

#: Most iterations of the fixed point. It contracts by the factor kappa of the Notes of
#: :class:`JointFriction` per iteration (kappa ~ mu r / l, about 1e-2 for a pin of radius
#: r = l / 10 and mu = 0.1), so 50 iterations reach 1e-12 for any kappa below 0.57; a sample
#: that needs more is a self-locking joint and is failed (NaN accelerations).
FRICTION_MAX_ITER: int = 50


def _number(arg: str, label: str, value: Any, unit: str, *, positive: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"`{arg}` of {label} must be a real number [{unit}], got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        bound = "> 0" if positive else ">= 0"
        raise InputError(f"`{arg}` of {label} must be finite and {bound} [{unit}], got {value!r}")
    return v


class JointFriction(ForceElement):
    """Coulomb friction in a revolute or prismatic joint, regularised by a tanh law.

    Parameters
    ----------
    joint : Revolute or Prismatic
        The joint, already added to the model (``model.add_joint``).
    mu : float
        Nominal friction coefficient, >= 0 (per sample through ``Parameters.friction``).
    radius : float, optional
        Pin radius [m], > 0: required for a revolute joint (the lever arm of the friction
        force on the pin's surface), not accepted for a prismatic one.
    v_reg : float
        Regularisation speed, > 0: a sliding velocity [m/s] for a prismatic joint, a
        rotation rate [rad/s] for a revolute one. Default 1e-3.
    name : str, optional
        Default ``"friction_<joint name>"``.

    Notes
    -----
    **Law.** With :math:`u` the joint axis (fixed in body i), the relative sliding velocity
    :math:`s = u \\cdot (v_{P_j} - v_{P_i})` of body j's joint point (prismatic) or the
    relative rotation rate :math:`s = u \\cdot (\\omega_j - \\omega_i)` (revolute), and the
    normal reaction :math:`N`, the friction on body j is

    .. math:: f = -\\mu\\, N \\tanh(s / v_{reg})\\, u \\quad\\text{(prismatic: a force at
              } P_j), \\qquad \\tau = -\\mu\\, r\\, N \\tanh(s / v_{reg})\\, u
              \\quad\\text{(revolute: a torque)},

    and the opposite on body i (the force at the same place). :math:`N` is the magnitude of
    the joint's reaction force perpendicular to the axis, from the Lagrange multipliers
    (:meth:`BoundModel.joint_reactions` gives the same force): for a prismatic joint the
    force that keeps body j on the line, for a revolute joint the radial load on the pin,
    whose friction at the pin surface has lever arm ``radius``. Not modelled: the friction
    due to the reaction moments (a slider's edge loads, a pin's bending moment) and the
    axial thrust of a revolute joint; they need the joint's length and bearing design.

    **Regularisation.** ``tanh(s / v_reg)`` is the standard smooth Coulomb law (e.g.
    Andersson, Söderberg & Björklund 2007 [1]_; Pennestrì et al. 2016 [2]_): a smooth
    right-hand side that explicit and implicit integrators take as it is, no event
    detection, and a friction force continuous in the parameters, which common random
    numbers need for a smooth robust cost. Its error is at stick: where the exact law holds
    a joint still if the applied load stays below ``mu N``, the regularised one lets it creep
    at the speed that balances the load ``F``, :math:`s_c = v_{reg}\\,
    \\mathrm{artanh}(F / \\mu N)`, so a stuck joint drifts by ``s_c t`` over a time ``t``.
    In sliding, the friction lacks :math:`\\mu N (1 - \\tanh(|s|/v_{reg}))`, below
    :math:`2 \\mu N e^{-2|s|/v_{reg}}`; a joint that starts sliding from rest with
    acceleration ``a`` has a velocity in excess of at most
    :math:`\\mu N v_{reg} \\ln 2 / (m a)` once under way. Choose ``v_reg`` well below the
    sliding speeds of interest. Near stick the law is a viscous damper of coefficient
    :math:`\\mu N / v_{reg}` (times :math:`r` for a revolute joint), a stiff term: the fixed
    step of ``method="rk4"`` must stay below :math:`2.78\\, m_{eff} v_{reg} / (\\mu N)`;
    for a smaller ``v_reg`` use the stiff error-controlled ``method="Radau"`` (a block stuck
    on a slope with ``v_reg = 1e-3`` m/s: the creep speed to 1e-9 relative, 420 evaluations
    over 0.5 s). The fixed-step generalized-alpha is no cure: with a step far above that
    bound its Newton iterations do not settle on stick and the slip speed chatters. The
    static equilibrium is the frictionless one (no friction at rest), and a linearisation
    about rest sees this damper.

    **Coupling with the reactions.** Friction enters Eq. (1) as a generalized force
    :math:`Q_f(N)`, linear in the vector :math:`N` of normal forces once the state is given;
    the multipliers are :math:`\\lambda(N) = \\lambda_0 + H N` with :math:`H = (C M^{-1}
    C^T)^{-1} C M^{-1} \\partial Q_f / \\partial N`, and :math:`N = |P \\lambda(N)|`
    (:math:`P`: the joints' rows, projected perpendicular to their axes). The fixed point
    :math:`N_{k+1} = |P \\lambda(N_k)|` starts from the frictionless reactions and contracts
    by :math:`\\kappa = \\|P H\\|`, the change of normal force per unit of normal force through
    the friction it causes: about :math:`\\mu r m d / J_O` for a pendulum of mass m, centre of
    mass at d from a pin of radius r, inertia J_O about the pin, i.e. ``mu r / d`` at most;
    zero when friction acts along a guide that carries no moment (a block on a slope). It
    stops at :data:`FRICTION_RTOL`, after about :math:`\\log(10^{-12}) / \\log \\kappa`
    iterations: 8 for a pendulum with :math:`\\kappa = 0.03`, 1 for the block on a slope.
    Where :math:`\\kappa \\geq 1`, rigid bodies with Coulomb
    friction have no unique solution (self-locking, Painlevé's paradox [3]_); the iteration
    then does not converge within :data:`FRICTION_MAX_ITER` and the sample gets NaN
    accelerations (the integrators report it as diverged).

    References
    ----------
    .. [1] S. Andersson, A. Söderberg, S. Björklund, "Friction models for sliding dry,
       boundary and mixed lubricated contacts", Tribology International 40 (2007) 580-587.
    .. [2] E. Pennestrì, V. Rossi, P. Salvini, P. P. Valentini, "Review and comparison of
       dry friction force models", Nonlinear Dynamics 83 (2016) 1785-1801.
    .. [3] F. Pfeiffer, C. Glocker, Multibody Dynamics with Unilateral Contacts, Wiley, 1996,
       ch. 7 (existence and uniqueness with Coulomb friction).

    Examples
    --------
    >>> import numpy as np
    >>> from robustmbs import multibody as mb
    >>> m = mb.Model(gravity=(0, 0, -9.81))
    >>> arm = m.add_body("arm", mass=1.0, inertia=np.diag([1e-3] * 3), position=(1, 0, 0))
    >>> pin = m.add_joint(mb.Revolute(m.ground, arm, point=(0, 0, 0), axis=(0, 1, 0)))
    >>> fr = m.add_force(mb.JointFriction(pin, mu=0.2, radius=0.01, v_reg=1e-2))
    >>> params = m.assemble().parameters(3)
    >>> params.set_element(fr.name, mu=[0.0, 0.2, 0.4])
    >>> params.friction["mu"].shape
    (3, 1)
    """

    kind = "joint_friction"

    def __init__(
        self,
        joint: Joint,
        mu: float,
        *,
        radius: float | None = None,
        v_reg: float = 1e-3,
        name: str | None = None,
    ):
        if not isinstance(joint, (Revolute, Prismatic)):
            raise InputError(
                f"`joint` of a JointFriction must be a Revolute or Prismatic joint, got {joint!r}"
            )
        super().__init__(joint.body_i, joint.body_j, name or f"friction_{joint.name}")
        label = f"friction element '{self.name}'"
        self.joint = joint
        self.mu = _number("mu", label, mu, "-", positive=False)
        if isinstance(joint, Revolute):
            if radius is None:
                raise InputError(
                    f"`radius` of {label} must be given for revolute joint '{joint.name}': the "
                    "pin radius [m], the lever arm of the friction force, got None"
                )
            self.radius: float | None = _number("radius", label, radius, "m", positive=True)
        else:
            if radius is not None:
                raise InputError(
                    f"`radius` of {label} applies to revolute joints only; joint "
                    f"'{joint.name}' is prismatic, got radius={radius!r} (leave it out)"
                )
            self.radius = None
        unit = "rad/s" if isinstance(joint, Revolute) else "m/s"
        self.v_reg = _number("v_reg", label, v_reg, unit, positive=True)

    def __repr__(self) -> str:
        return f"JointFriction({self.name!r}, joint={self.joint.name!r}, mu={self.mu})"


def friction_problems(asm) -> list[str]:
    """Structural problems of the friction elements of an assembly (empty when none)."""
    out: list[str] = []
    seen: dict[int, str] = {}
    for f in asm.frictions:
        if not any(j is f.joint for j in asm.joints):
            out.append(
                f"friction element '{f.name}' acts in joint '{f.joint.name}', which is not in "
                f"model '{asm.model.name}': add the joint with add_joint first"
            )
            continue
        if id(f.joint) in seen:
            out.append(
                f"joint '{f.joint.name}' has two friction elements, '{seen[id(f.joint)]}' and "
                f"'{f.name}': give it one"
            )
        seen[id(f.joint)] = f.name
        if asm._bi(f.body_i) >= asm.n_dynamic and asm._bi(f.body_j) >= asm.n_dynamic:
            out.append(
                f"friction element '{f.name}': joint '{f.joint.name}' joins no body with mass, "
                "so its motion is imposed and friction in it does nothing: remove it"
            )
    return out


def _mv(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", R, x)


def _mtv(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ji,...j->...i", R, x)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, b)


class FrictionSolver:
    """The friction elements of a bound model, evaluated with the multipliers.

    Built by ``BoundModel`` when the model has friction elements; called from
    ``BoundModel.accelerations`` after the frictionless solve (see the Notes of
    :class:`JointFriction` for the iteration).

    Attributes
    ----------
    stats : dict
        ``calls`` (evaluations), ``iterations`` (total), ``max_iterations`` (most in one
        call) and ``not_converged`` (sample evaluations failed for lack of convergence).
    """

    def __init__(self, bm) -> None:
        asm, params = bm.asm, bm.params
        fr = asm.frictions
        nd, nb = bm.nd, bm.nb
        self.n = n = len(fr)
        jk = np.array([next(k for k, j in enumerate(asm.joints) if j is f.joint) for f in fr], dtype=np.int64)
        self.bi = np.array([asm._bi(f.body_i) for f in fr], dtype=np.int64)
        self.bj = np.array([asm._bi(f.body_j) for f in fr], dtype=np.int64)
        self.revolute = np.array([isinstance(f.joint, Revolute) for f in fr])
        self.lever = np.array([f.radius if f.radius is not None else 1.0 for f in fr])
        self.v_reg = np.array([f.v_reg for f in fr])
        self.mu = params.friction["mu"]
        # axis in body i's frame and joint point on body j (from its shifted centre of mass)
        self.u_loc = _mtv(asm.ref_R[self.bi], params.joint_axis[:, jk])
        self.sj = asm._local_point(params, self.bj, params.joint_point[:, jk])
        # the force-carrying (dot2) rows of these joints among the bound model's rows; the
        # force on body j is read from C: body j's columns, or minus body i's (massless j)
        q, f_of, col, sign = [], [], [], []
        for pos, row in enumerate(bm.rows):
            if row < asm.n_dot1:
                continue  # dot1 rows carry a torque only
            hits = np.flatnonzero(jk == asm.row_joint[row])
            if not hits.size:
                continue
            f = int(hits[0])
            q.append(pos)
            f_of.append(f)
            if self.bj[f] < nd:
                col.append(6 * self.bj[f])
                sign.append(1.0)
            else:
                col.append(6 * self.bi[f])
                sign.append(-1.0)
        self.q = np.array(q, dtype=np.int64)
        self.cols = np.array(col, dtype=np.int64)[:, None] + np.arange(3)
        self.sign = np.array(sign)
        self.sel = np.zeros((n, len(q)))
        self.sel[f_of, np.arange(len(q))] = 1.0
        # incidence of the elements on the bodies (ground and massless rows are dropped)
        self.inc_i = np.zeros((nd, n))
        self.inc_j = np.zeros((nd, n))
        for f in range(n):
            if self.bi[f] < nd:
                self.inc_i[self.bi[f], f] = 1.0
            if self.bj[f] < nd:
                self.inc_j[self.bj[f], f] = 1.0
        self.nb = nb
        self.stats = {"calls": 0, "iterations": 0, "max_iterations": 0, "not_converged": 0}

    def reaction_forces(self, C: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """World reaction force of each friction joint on its body j, (S, n, 3) [N]."""
        Ct = C[:, self.q[:, None], self.cols]
        contrib = -(lam[:, self.q] * self.sign)[..., None] * Ct
        return np.einsum("fe,sek->sfk", self.sel, contrib)

    def _normal(self, C, lam, u):
        F = self.reaction_forces(C, lam)
        Fp = F - _dot(F, u)[..., None] * u
        return np.sqrt(_dot(Fp, Fp))

    def slip(self, full) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World axes u, slip speeds s (S, n), joint points P_j and body-i arms (S, n, 3)."""
        r, R, v, W = full
        bi, bj = self.bi, self.bj
        u = _mv(R[:, bi], self.u_loc)
        swj = _mv(R[:, bj], self.sj)
        Pj = r[:, bj] + swj
        arm_i = Pj - r[:, bi]
        v_rel = v[:, bj] + cross(W[:, bj], swj) - v[:, bi] - cross(W[:, bi], arm_i)
        w_rel = W[:, bj] - W[:, bi]
        s = np.where(self.revolute, _dot(u, w_rel), _dot(u, v_rel))
        return u, s, swj, arm_i

    def unit_accelerations(self, bm, full, u, swj, arm_i) -> np.ndarray:
        """Free accelerations (S, 6 nd, n) of a unit friction magnitude in each element.

        A unit magnitude is a force of 1 N along -u on body j (prismatic) or a torque of
        1 N m about -u (revolute), and the opposite on body i; columns in the layout of
        ``a_free`` (world translation, body-frame rotation, per dynamic body).
        """
        R = full[1]
        nd = bm.nd
        S = bm.n_samples
        rev = self.revolute[:, None]
        fj = np.where(rev, 0.0, -u)
        tj_about_j = np.where(rev, -u, cross(swj, fj))
        ti_about_i = np.where(rev, u, cross(arm_i, -fj))
        F = np.einsum("bn,snk->snbk", self.inc_j, fj) - np.einsum("bn,snk->snbk", self.inc_i, fj)
        T = np.einsum("bn,snk->snbk", self.inc_j, tj_about_j) + np.einsum("bn,snk->snbk", self.inc_i, ti_about_i)
        Rd = R[:, None, :nd]
        Tb = _mtv(Rd, T)
        a = np.concatenate(
            [F / bm.m[:, None, :, None], np.einsum("sbij,snbj->snbi", bm.Jinv, Tb)], axis=-1
        )
        return a.reshape(S, self.n, 6 * nd).transpose(0, 2, 1)

    def power(self, full, C: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Power the friction elements take out of the motion [W], (S,), >= 0.

        ``sum mu r N tanh(s / v_reg) s`` over the elements: the magnitude that :meth:`solve`
        applies against the slip times the slip speed ``s``, ``N`` from the multipliers
        ``lam`` of that solution (the fixed point's normal force).
        """
        u, s, _, _ = self.slip(full)
        mag = self.mu * self.lever * np.tanh(s / self.v_reg) * self._normal(C, lam, u)
        return np.sum(mag * s, axis=-1)

    def solve(self, bm, full, C, A, a_free, lam0) -> tuple[np.ndarray, np.ndarray]:
        """Free accelerations with friction and the multipliers, at the fixed point.

        Parameters
        ----------
        bm : BoundModel
        full : tuple of ndarray
            Full body arrays ``(r, R, v, W)`` of ``BoundModel._full``.
        C : ndarray, shape (S, nr, 6 nd)
            Constraint Jacobian (body-frame angular columns).
        A : ndarray, shape (S, nr, nr)
            ``C M^-1 C^T``.
        a_free : ndarray, shape (S, 6 nd)
            ``M^-1 (Q - k)`` without friction.
        lam0 : ndarray, shape (S, nr)
            The frictionless multipliers.

        Returns
        -------
        a_free, lam : ndarray, shapes (S, 6 nd) and (S, nr)
            With friction; the accelerations are ``a_free - M^-1 C^T lam`` as without.
        """
        u, s, swj, arm_i = self.slip(full)
        Gu = self.unit_accelerations(bm, full, u, swj, arm_i)
        H = np.linalg.solve(A, C @ Gu)
        coef = self.mu * self.lever * np.tanh(s / self.v_reg)
        N = self._normal(C, lam0, u)
        converged = np.zeros(N.shape[0], dtype=bool)
        it = 0
        while it < FRICTION_MAX_ITER and not np.all(converged):
            it += 1
            lam = lam0 + np.einsum("srn,sn->sr", H, coef * N)
            N_new = self._normal(C, lam, u)
            change = np.max(np.abs(N_new - N), axis=-1)
            N = N_new
            converged = change <= FRICTION_RTOL * np.max(N, axis=-1)
        mag = coef * N
        lam = lam0 + np.einsum("srn,sn->sr", H, mag)
        a = a_free + np.einsum("skn,sn->sk", Gu, mag)
        st = self.stats
        st["calls"] += 1
        st["iterations"] += it
        st["max_iterations"] = max(st["max_iterations"], it)
        if not np.all(converged):
            bad = ~converged
            st["not_converged"] += int(np.count_nonzero(bad))
            a[bad] = np.nan
            lam[bad] = np.nan
        return a, lam
