"""A cache entry holding the nominal model terms M*(q), C*(q, v) v, so that every
output and derivative of a system evaluates the nominal model once per context."""

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import CacheEntry, InputPort, LeafSystem, ValueProducer

from systems.reduced_model import ReducedModel
from systems.small_linalg import Solve

__all__ = ["NominalTerms", "EvalFiniteInput", "DeclareNominalTermsCache"]


@dataclasses.dataclass
class NominalTerms:
    """M*(q) (n, n), C*(q, v) v (n,), and a Cholesky factor of M* for solves."""

    mass_matrix: np.ndarray
    bias: np.ndarray
    cholesky: np.ndarray

    def Solve(self, rhs: np.ndarray) -> np.ndarray:
        """M*^-1 rhs."""
        y = Solve(self.cholesky, rhs)
        return Solve(self.cholesky.T, y)


def EvalFiniteInput(system: LeafSystem, port: InputPort, context) -> np.ndarray:
    """`port`'s value at `context`, refused (ValueError naming the system, the port
    and the value) unless finite. Guards the dynamics models: a non-finite q or
    v would otherwise reach a Drake assertion, which ends the process
    (SystemExit) instead of raising an ordinary exception."""
    value = port.Eval(context)
    # math.isfinite over the few floats: a fifth of np.isfinite(value).all().
    if not all(map(math.isfinite, value.tolist())):
        raise ValueError(
            f"{system.get_name()}: input {port.get_name()} = {value.tolist()} is not "
            "finite (the dynamics model is evaluated at it)"
        )
    return value


def DeclareNominalTermsCache(
    system: LeafSystem, nominal: ReducedModel, q: InputPort, v: InputPort
) -> CacheEntry:
    """Declares on `system` a cache entry of `NominalTerms` at inputs (q, v)."""
    n = nominal.num_reduced()

    def calc(context, value):
        M, bias = nominal.CalcMassMatrixAndBiasTermUnchecked(
            EvalFiniteInput(system, q, context), EvalFiniteInput(system, v, context)
        )
        value.set_value(NominalTerms(M, bias, np.linalg.cholesky(M)))

    zeros = NominalTerms(np.eye(n), np.zeros(n), np.eye(n))
    return system.DeclareCacheEntry(
        description="nominal model terms M*(q), C*(q, v) v",
        value_producer=ValueProducer(
            allocate=lambda: AbstractValue.Make(zeros), calc=calc
        ),
        prerequisites_of_calc={q.ticket(), v.ticket()},
    )
