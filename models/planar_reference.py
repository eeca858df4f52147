"""Closed-form Lagrangian model of the planar two-link free flyer.

Derived from the geometry of MODEL.md by hand, independently of Drake and of
the SDF files: it is the reference the tests check the Drake plant and the
reduced model against, and the model of the benchmark's hand-written NumPy
baseline. The controllers of this project never use it.

With zero linear momentum the system's centre of mass is fixed, so with
rho_i(q) the position of body i's COM relative to the system COM,

    T = 1/2 sum_i (m_i |d rho_i/dt|^2 + I_i (w_i . qdot)^2) = 1/2 qdot' M*(q) qdot,
    M*(q) = sum_i m_i J_i' J_i + I_i w_i w_i',       J_i = d rho_i / dq,

with w_0 = [1, 0, 0], w_1 = [1, 1, 0], w_2 = w_t = [1, 1, 1] (absolute angles
phi = w . q), and Lagrange's equations give
(C* qdot)_k = sum_ij (dM_kj/dq_i - 1/2 dM_ij/dq_k) qdot_i qdot_j.
"""

import numpy as np

from models.parameters import PlanarFreeFlyerParameters

__all__ = ["PlanarReferenceModel"]

_W = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]])


class PlanarReferenceModel:
    """M*(q), C*(q, qdot) qdot and COM positions of the planar benchmark."""

    def __init__(self, parameters: PlanarFreeFlyerParameters):
        p = self.parameters = parameters
        # Each body COM relative to the base COM r0 as a sum of terms
        # length * e(w[k] . q + offset).
        base_to_com = [
            [],
            [(p.b0, 0, 0.0), (p.a1, 1, 0.0)],
            [(p.b0, 0, 0.0), (p.a1 + p.b1, 1, 0.0), (p.a2, 2, 0.0)],
            [(p.b0, 0, 0.0), (p.a1 + p.b1, 1, 0.0), (p.a2 + p.b2, 2, 0.0),
             (p.a3, 2, p.qt)],
        ]  # fmt: skip
        self.masses = np.array([p.m0, p.m1, p.m2, p.mt])
        self.inertias = np.array([p.I0, p.I1, p.I2, p.It])
        self.angle_rows = [0, 1, 2, 2]
        total = self.masses.sum()
        # rho_i = c_i - sum_j m_j c_j / total, again as a sum of terms.
        self._terms = []
        for own in base_to_com:
            terms = [(length, k, off) for length, k, off in own]
            for j, other in enumerate(base_to_com):
                weight = self.masses[j] / total
                terms += [(-weight * length, k, off) for length, k, off in other]
            self._terms.append(terms)

    def _kinematics(self, q):
        """rho (4, 2), J (4, 2, 3), H (4, 3, 2, 3) with H[i, l] = dJ_i/dq_l."""
        q = np.asarray(q, dtype=float)
        rho = np.zeros((4, 2))
        J = np.zeros((4, 2, 3))
        H = np.zeros((4, 3, 2, 3))
        for i, terms in enumerate(self._terms):
            for length, k, off in terms:
                w = _W[k]
                phi = w @ q + off
                e = np.array([np.cos(phi), np.sin(phi)])
                de = np.array([-np.sin(phi), np.cos(phi)])
                rho[i] += length * e
                J[i] += length * np.outer(de, w)
                H[i] += -length * np.einsum("l,a,c->lac", w, e, w)
        return rho, J, H

    def CalcComPositions(self, q) -> np.ndarray:
        """(4, 2) COM positions of base, link 1, link 2, target relative to the
        system's centre of mass."""
        return self._kinematics(q)[0]

    def CalcMassMatrix(self, q) -> np.ndarray:
        _, J, _ = self._kinematics(q)
        M = np.einsum("i,iak,ial->kl", self.masses, J, J)
        for inertia, row in zip(self.inertias, self.angle_rows, strict=True):
            M += inertia * np.outer(_W[row], _W[row])
        return M

    def CalcMassMatrixDerivatives(self, q) -> np.ndarray:
        """dM[l] = dM*/dq_l, shape (3, 3, 3)."""
        _, J, H = self._kinematics(q)
        half = np.einsum("i,ilak,iam->lkm", self.masses, H, J)
        return half + half.transpose(0, 2, 1)

    def CalcBiasTerm(self, q, qdot) -> np.ndarray:
        """C*(q, qdot) qdot from the Christoffel symbols of M*."""
        qdot = np.asarray(qdot, dtype=float)
        dM = self.CalcMassMatrixDerivatives(q)
        first = np.einsum("ikj,i,j->k", dM, qdot, qdot)
        second = 0.5 * np.einsum("kij,i,j->k", dM, qdot, qdot)
        return first - second

    def CalcKineticEnergy(self, q, qdot) -> float:
        qdot = np.asarray(qdot, dtype=float)
        return 0.5 * qdot @ self.CalcMassMatrix(q) @ qdot

    def CalcForwardDynamics(self, q, qdot, tau) -> np.ndarray:
        return np.linalg.solve(self.CalcMassMatrix(q), tau - self.CalcBiasTerm(q, qdot))
