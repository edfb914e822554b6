"""The symbolic side of the paper's Sec. IV: the Taylor terms Ψ_q and their derivatives.

On the augmented state ξ = [x, u] with u̇ = 0 (the Remark of Sec. IV-B), eq. (13) reads
Ψ_0 = Id, Ψ_{q+1} = J(Ψ_q)·[f; 0]. Only the state rows of Ψ_q are kept (the control rows are u for
q = 0 and 0 afterwards). The flow of eq. (14) and its derivatives with respect to z = [x, u, τ] are
linear in these terms with coefficients τ^q/q!, so the terms are all that needs generating.
symengine does the differentiation (sympy took minutes on the quadcopter; symengine takes a second).
"""
from __future__ import annotations

import dataclasses

import symengine as se
import sympy

from bo_ddp_gym.models.base import DynamicsModel


@dataclasses.dataclass
class TaylorTerms:
    """Structurally non-zero entries of Ψ_q, J(Ψ_q) and H(Ψ_q) for q = 1..order, in symbols `xi`.

    psi[q-1][i] is Ψ_q[i]; jac maps (q, i, a) → ∂Ψ_q[i]/∂ξ_a; hess maps (q, i, a, b), a ≤ b,
    → ∂²Ψ_q[i]/∂ξ_a∂ξ_b. Entries that are identically zero are absent.
    """

    n: int
    m: int
    order: int
    xi: list
    f: list
    psi: list
    jac: dict
    hess: dict


def augmented_symbols(model: DynamicsModel) -> tuple[list, list]:
    """Canonical symbols ξ_0..ξ_{n+m-1} and the vector field f rewritten in them (symengine)."""
    xi = [se.Symbol(f"xi_{i}") for i in range(model.n + model.m)]
    subs = {sympy.Symbol(s.name, real=True): sympy.Symbol(f"xi_{i}") for i, s in enumerate(model.x_sym + model.u_sym)}
    f = [se.sympify(fi.xreplace(subs)) for fi in model.vector_field()]
    return xi, f


def taylor_terms(model: DynamicsModel, order: int, with_hessians: bool = True) -> TaylorTerms:
    """Ψ_1..Ψ_order of eq. (13) with Jacobians (and, optionally, Hessians) w.r.t. ξ = [x, u]."""
    n, m = model.n, model.m
    xi, f = augmented_symbols(model)
    psi: list[list] = []
    jac: dict = {}
    hess: dict = {}
    prev = list(xi[:n])
    for q in range(1, order + 1):
        # Ψ_q[i] = Σ_j ∂Ψ_{q-1}[i]/∂x_j · f_j  (u̇ = 0 removes the control columns)
        cur = []
        for i in range(n):
            e = prev[i]
            free = e.free_symbols
            terms = [se.diff(e, xi[j]) * f[j] for j in range(n) if xi[j] in free]
            cur.append(se.Add(*terms) if terms else se.Integer(0))
        psi.append(cur)
        for i, e in enumerate(cur):
            free = e.free_symbols
            for a in range(n + m):
                if xi[a] not in free:
                    continue
                da = se.diff(e, xi[a])
                if da == 0:
                    continue
                jac[(q, i, a)] = da
                if not with_hessians:
                    continue
                free_a = da.free_symbols
                for b in range(a, n + m):
                    if xi[b] in free_a:
                        dab = se.diff(da, xi[b])
                        if dab != 0:
                            hess[(q, i, a, b)] = dab
        prev = cur
    return TaylorTerms(n=n, m=m, order=order, xi=xi, f=f, psi=psi, jac=jac, hess=hess)
