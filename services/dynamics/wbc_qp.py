"""The numerics of the whole-body controller's QP (wbc.py): its blocks from one step's task
targets (`QpTasks`), and a fast solve that gives the full QP's minimiser.

Variables x = [q̈ (nv), φ (3 per support point)], φ in units of `f_scale` newtons. The costs on
q̈ are a diagonal plus a few weighted rows (swing feet, a foot on an edge rolling flat), so its
Hessian D + Lᵀ W L is inverted by the Woodbury identity; the costs on φ are dense but small.
Equalities: the floating base M[:6] q̈ − Jcᵀ[:6] φ = −h[:6] and the stance feet's J q̈ = b.
Inequalities: bounds on φ (normal force) and its friction pyramids; bounds on q̈ (joint limits)
and the torque limits −lim ≤ M[6:] q̈ + h[6:] − Jcᵀ[6:] φ ≤ lim.

`QpSolver.solve` first drops the inequalities on q̈. Without them q̈ enters only the costs and
the equalities, so it is eliminated exactly (the KKT system's Schur complement), leaving a QP
in φ alone (3 per support point, at most a few dozen variables) with Hessian Hf + Fᵀ S⁻¹ F,
S = E H_q⁻¹ Eᵀ. Its minimiser, with the q̈ it implies, is the full QP's whenever that q̈ keeps
the dropped rows: a relaxation's minimiser that is feasible for the full problem is the full
problem's, and the QP is strictly convex, so that minimiser is unique. When a dropped row is
broken (a joint at its limit, a torque at its limit) the full QP is solved as it stands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import daqp
import mujoco
import numpy as np
from scipy.linalg import lapack

_EQ = 5  # daqp's sense flag of an equality row
_BIG = 1e9


@dataclass
class QpTasks:
    """One control step's task targets in QP form.

    `diag`, `lin`: the q̈ cost's diagonal Hessian and linear term (regularisation, root,
    orientation, posture); `rows`: weighted least-squares costs (w, J (k, nv), a (k,)) adding
    ½ w ‖J q̈ − a‖²; `eq`: the stance feet's equalities (J (k, nv), b (k,)); `points` (nc, 4):
    support points as rows (body, x, y, z); `com` the centre of mass, `com_acc` its target
    acceleration less gravity and `angmom_rate` the target rate of the centroidal angular
    momentum; `lo_q`, `hi_q` (nv,) bounds on q̈.
    """

    diag: np.ndarray
    lin: np.ndarray
    rows: list[tuple[float, np.ndarray, np.ndarray]]
    eq: list[tuple[np.ndarray, np.ndarray]]
    points: np.ndarray
    com: np.ndarray
    com_acc: np.ndarray
    angmom_rate: np.ndarray
    lo_q: np.ndarray
    hi_q: np.ndarray


@dataclass(frozen=True)
class QpWeights:
    """The constants of the QP: force units and weights, friction and force bounds."""

    f_scale: float  # N per unit of φ
    mass: float  # kg
    w_force: float
    w_com: float
    w_angmom: float
    friction: float
    f_min: float  # unit of φ
    f_max: float


@dataclass
class QpSolution:
    """The minimiser (q̈, φ) and the joint torques (nv − 6,) in DoF order (unclipped)."""

    q_acc: np.ndarray
    phi: np.ndarray
    tau_dof: np.ndarray


class QpSolver:
    """The QP of one controller (module docstring); `full_solves` counts the steps that
    needed the full QP."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, lim_dof: np.ndarray,
                 weights: QpWeights) -> None:
        self.m, self.d = model, data
        self.nv = model.nv
        self.lim_dof = lim_dof
        self.w = weights
        self._jl = np.zeros((3, self.nv))
        self._jr = np.zeros((3, self.nv))
        self._const: dict[int, tuple[np.ndarray, ...]] = {}
        self.full_solves = 0

    # -- blocks ------------------------------------------------------------------------------

    def contact_jacobian(self, points: np.ndarray) -> np.ndarray:
        """Jc (3 nc, nv), rows of the support points' linear Jacobians times f_scale: one
        mj_jacBody per body, moved to each point by J_p = J_body − [p − x_body]× J_rot."""
        nc = points.shape[0]
        if nc == 0:
            return np.zeros((0, self.nv))
        bodies = points[:, 0]
        Jc = np.empty((nc, 3, self.nv))
        # the rows come in runs of one body each (the support points of one foot)
        cuts = [0, *(np.flatnonzero(bodies[1:] != bodies[:-1]) + 1).tolist(), nc]
        xpos = self.d.xpos
        for a, b in zip(cuts[:-1], cuts[1:], strict=False):
            body = int(bodies[a])
            mujoco.mj_jacBody(self.m, self.d, self._jl, self._jr, body)
            np.subtract(self._jl, _skew(points[a:b, 1:] - xpos[body]) @ self._jr, out=Jc[a:b])
        Jc = Jc.reshape(3 * nc, self.nv)
        Jc *= self.w.f_scale
        return Jc

    def force_costs(self, tasks: QpTasks) -> tuple[np.ndarray, np.ndarray]:
        """(Hf, ff) on φ: the centre of mass's acceleration Σf/m + g on its target, the
        centroidal angular momentum's rate Σ (p − c) × f on its target, regularisation."""
        w = self.w
        nc = tasks.points.shape[0]
        # √w_angmom f_scale [p − c]× of each point side by side (3, 3 nc)
        skew = _skew(tasks.points[:, 1:] - tasks.com).transpose(1, 0, 2).reshape(3, 3 * nc)
        skew *= math.sqrt(w.w_angmom) * w.f_scale
        Hf = skew.T @ skew
        Hf += self._blocks(nc)[0]
        ff = skew.T @ (-math.sqrt(w.w_angmom) * tasks.angmom_rate)
        ff.reshape(nc, 3)[:] -= (w.w_com * w.f_scale / w.mass) * tasks.com_acc
        return Hf, ff

    def _blocks(self, nc: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                        np.ndarray]:
        """The constant blocks of nc support points: the force cost's constant Hessian
        (regularisation and the centre of mass's w_com s² Σ_ij φ_iᵀ φ_j), the friction
        pyramids' rows (4 nc, 3 nc) on φ (|fx|, |fy| ≤ μ fz), the bounds (lower, upper) on φ
        and the friction rows, and daqp's sense flags of the φ-only QP (all inequalities)."""
        blocks = self._const.get(nc)
        if blocks is None:
            w = self.w
            s = w.f_scale / w.mass
            H0 = (w.w_com * s * s) * np.kron(np.ones((nc, nc)), np.eye(3))
            H0[np.diag_indices(3 * nc)] += w.w_force
            rows = np.zeros((4 * nc, 3 * nc))
            for c in range(nc):
                ix, iy, iz = 3 * c, 3 * c + 1, 3 * c + 2
                rows[4 * c, [ix, iz]] = [1.0, -w.friction]
                rows[4 * c + 1, [ix, iz]] = [-1.0, -w.friction]
                rows[4 * c + 2, [iy, iz]] = [1.0, -w.friction]
                rows[4 * c + 3, [iy, iz]] = [-1.0, -w.friction]
            lo = np.concatenate([np.tile([-_BIG, -_BIG, w.f_min], nc), np.full(4 * nc, -_BIG)])
            hi = np.concatenate([np.tile([_BIG, _BIG, w.f_max], nc), np.zeros(4 * nc)])
            blocks = (H0, rows, lo, hi, np.zeros(7 * nc, dtype=np.int32))
            self._const[nc] = blocks
        return blocks

    # -- solves ------------------------------------------------------------------------------

    def solve(self, M: np.ndarray, h: np.ndarray, tasks: QpTasks) -> QpSolution | None:
        """The full QP's minimiser (module docstring), or None where daqp finds none."""
        Jc = self.contact_jacobian(tasks.points)
        Hf, ff = self.force_costs(tasks)
        sol = self._reduced(M, h, tasks, Jc, Hf, ff)
        if sol is not None:
            tau = sol.tau_dof
            if ((sol.q_acc >= tasks.lo_q).all() and (sol.q_acc <= tasks.hi_q).all()
                    and (np.abs(tau) <= self.lim_dof).all()):
                return sol
        self.full_solves += 1
        return self._full(M, h, tasks, Jc, Hf, ff)

    def _low_rank(self, tasks: QpTasks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The weighted rows stacked: L (k, nv), their weights (k,), targets (k,)."""
        if not tasks.rows:
            return np.zeros((0, self.nv)), np.zeros(0), np.zeros(0)
        L = np.concatenate([J for _, J, _ in tasks.rows])
        wv = np.concatenate([np.full(len(a), w) for w, _, a in tasks.rows])
        a = np.concatenate([a for _, _, a in tasks.rows])
        return L, wv, a

    def _equalities(self, M: np.ndarray, h: np.ndarray, tasks: QpTasks
                    ) -> tuple[np.ndarray, np.ndarray]:
        """E (m, nv), e (m,): the floating base's rows first (their φ part is −Jcᵀ[:6]),
        then the stance feet's."""
        E = np.concatenate([M[:6], *(J for J, _ in tasks.eq)])
        e = np.concatenate([-h[:6], *(b for _, b in tasks.eq)])
        return E, e

    def _reduced(self, M: np.ndarray, h: np.ndarray, tasks: QpTasks, Jc: np.ndarray,
                 Hf: np.ndarray, ff: np.ndarray) -> QpSolution | None:
        """The QP without its inequalities on q̈, q̈ eliminated; None where it has no
        solution. With H_q = D + Lᵀ W L, E q̈ + F φ = e (F: −Jcᵀ[:6] on the base rows, zero on
        the feet's) and S = E H_q⁻¹ Eᵀ: for given φ the minimising q̈ = H_q⁻¹ (Eᵀ λ − fq), λ =
        S⁻¹ (e + E H_q⁻¹ fq − F φ), and what is left of the cost is ½ φᵀ (Hf + Fᵀ S⁻¹ F) φ +
        (ff − Fᵀ S⁻¹ (e + E H_q⁻¹ fq))ᵀ φ."""
        d = tasks.diag
        E, e = self._equalities(M, h, tasks)
        m = E.shape[0]
        if tasks.rows:  # H_q⁻¹ [Eᵀ, fq]: D⁻¹ X − D⁻¹ Lᵀ (W⁻¹ + L D⁻¹ Lᵀ)⁻¹ L D⁻¹ X
            Y = np.empty((self.nv, m + 1))
            Y[:, :m] = E.T
            L, wv, a = self._low_rank(tasks)
            Y[:, m] = tasks.lin - L.T @ (wv * a)
            Y /= d[:, None]
            U = L / d
            C = U @ L.T
            C[np.diag_indices(L.shape[0])] += 1.0 / wv
            _, CY, info = lapack.dposv(C, L @ Y)
            if info:
                return None
            Y -= U.T @ CY
            YE, Yf = Y[:, :m], Y[:, m]
        else:
            YE = np.divide(E.T, d[:, None], order="C")
            Yf = tasks.lin / d
        nf = Jc.shape[0]
        R = np.zeros((m, 1 + nf))  # [e + E H_q⁻¹ fq, F]
        np.add(E @ Yf, e, out=R[:, 0])
        Fb = R[:6, 1:]
        np.negative(Jc[:, :6].T, out=Fb)
        _, G, info = lapack.dposv(E @ YE, R)  # S⁻¹ R
        if info:
            return None
        if nf:
            Hr = Fb.T @ G[:6, 1:]
            Hr += Hr.T
            Hr *= 0.5
            Hr += Hf
            _, rows, lo, hi, sense = self._blocks(nf // 3)
            phi, _, flag, _ = daqp.solve(Hr, ff - Fb.T @ G[:6, 0], rows, hi, lo, sense)
            if flag < 1 or not np.isfinite(phi).all():
                return None
            lam = G[:, 0] - G[:, 1:] @ phi
        else:
            phi, lam = np.zeros(0), G[:, 0]
        q_acc = YE @ lam
        q_acc -= Yf
        tau = M[6:] @ q_acc
        tau += h[6:]
        tau -= Jc[:, 6:].T @ phi
        return QpSolution(q_acc, phi, tau)

    def _full(self, M: np.ndarray, h: np.ndarray, tasks: QpTasks, Jc: np.ndarray,
              Hf: np.ndarray, ff: np.ndarray) -> QpSolution | None:
        """The whole QP in daqp's form: simple bounds on q̈ and φ, then the equalities, the
        friction pyramids and the torque limits as rows."""
        nv, nf = self.nv, Jc.shape[0]
        n = nv + nf
        L, wv, a = self._low_rank(tasks)
        H = np.zeros((n, n))
        H[:nv, :nv] = L.T @ (wv[:, None] * L)
        H[np.arange(nv), np.arange(nv)] += tasks.diag
        H[nv:, nv:] = Hf
        f = np.concatenate([tasks.lin - L.T @ (wv * a), ff])
        E, e = self._equalities(M, h, tasks)
        A_eq = np.hstack([E, np.zeros((E.shape[0], nf))])
        A_eq[:6, nv:] = -Jc[:, :6].T
        _, rows, lo, hi, _ = self._blocks(nf // 3)
        fr = np.hstack([np.zeros((4 * (nf // 3), nv)), rows])
        tau = np.hstack([M[6:], -Jc[:, 6:].T])
        bl = np.concatenate([tasks.lo_q, lo[:nf], e, lo[nf:], -self.lim_dof - h[6:]])
        bu = np.concatenate([tasks.hi_q, hi[:nf], e, hi[nf:], self.lim_dof - h[6:]])
        sense = np.zeros(bl.shape[0], dtype=np.int32)
        sense[n : n + E.shape[0]] = _EQ
        x, _, flag, _ = daqp.solve(H, f, np.vstack([A_eq, fr, tau]), bu, bl, sense)
        if flag < 1 or not np.all(np.isfinite(x)):
            return None
        q_acc, phi = x[:nv], x[nv:]
        return QpSolution(q_acc, phi, M[6:] @ q_acc + h[6:] - Jc[:, 6:].T @ phi)


# [r]× = Σ_i r_i [e_i]×: row i holds [e_i]× flattened
_LEVI = np.array([[0, 0, 0, 0, 0, -1, 0, 1, 0],
                  [0, 0, 1, 0, 0, 0, -1, 0, 0],
                  [0, -1, 0, 1, 0, 0, 0, 0, 0]], dtype=float)


def _skew(r: np.ndarray) -> np.ndarray:
    """Cross-product matrices (n, 3, 3) of vectors r (n, 3): [r]× a = r × a."""
    return (r @ _LEVI).reshape(-1, 3, 3)
