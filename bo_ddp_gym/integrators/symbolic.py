"""The symbolic side of the paper's Sec. IV: the Taylor terms Ψ_q and their derivatives.

On the augmented state ξ = [x, u] with u̇ = 0 (the Remark of Sec. IV-B), eq. (13) reads
Ψ_0 = Id, Ψ_{q+1} = J(Ψ_q)·[f; 0]. Only the state rows of Ψ_q are kept (the control rows are u for
q = 0 and 0 afterwards). The flow of eq. (14) and its derivatives with respect to z = [x, u, τ] are
linear in these terms with coefficients τ^q/q!, so the terms are all that needs generating.
symengine does the differentiation (sympy took minutes on the quadcopter; symengine takes a second).

When the model declares control features v(u) (f = g(x, v(u)), see `DynamicsModel.control_features`),
the terms are generated on ξ = [x, v] instead, where they are smaller (v̇ = 0 as well), and the first
and second derivatives of v(u) are generated for the chain rule back to u.
"""
from __future__ import annotations

import dataclasses

import symengine as se
import sympy

from bo_ddp_gym.integrators import codegen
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
    features: ControlFeatures | None = None

    @property
    def mv(self) -> int:
        """Number of control coordinates in ξ (features if any, else controls)."""
        return len(self.xi) - self.n


@dataclasses.dataclass
class ControlFeatures:
    """v(u) in symbols `u`, with its structurally non-zero first (k, j) and second (k, j, l), j ≤ l,
    derivatives."""

    u: list
    v: list
    jac: dict
    hess: dict


def _renamed(exprs, symbols, names: list[str]) -> list:
    """sympy expressions in the model's `symbols` rewritten in plain symbols `names`, as symengine."""
    subs = {sympy.Symbol(s.name, real=True): sympy.Symbol(name) for s, name in zip(symbols, names)}
    return [se.sympify(sympy.sympify(e).xreplace(subs)) for e in exprs]


def _nonzero_derivatives(e, syms: list, with_hessians: bool = True):
    """Yield (a, ∂e/∂s_a, {b: ∂²e/∂s_a∂s_b for b ≥ a}) for the structurally non-zero entries only."""
    free = e.free_symbols
    for a, sa in enumerate(syms):
        if sa not in free:
            continue
        da = se.diff(e, sa)
        if da == 0:
            continue
        second = {}
        if with_hessians:
            free_a = da.free_symbols
            for b in range(a, len(syms)):
                if syms[b] in free_a:
                    dab = se.diff(da, syms[b])
                    if dab != 0:
                        second[b] = dab
        yield a, da, second


def augmented_symbols(model: DynamicsModel) -> tuple[list, list]:
    """Canonical symbols ξ_0..ξ_{n+m-1} and the vector field f rewritten in them (symengine)."""
    names = [f"xi_{i}" for i in range(model.n + model.m)]
    return [se.Symbol(name) for name in names], _renamed(model.vector_field(), model.x_sym + model.u_sym, names)


def feature_symbols(model: DynamicsModel) -> tuple[list, list, ControlFeatures] | None:
    """ξ = [x, v] symbols, g(x, v) in them and the features v(u), or None when the model has none."""
    v_exprs = model.control_features(model.u_sym)
    if v_exprs is None:
        return None
    u_names = [f"u_{j}" for j in range(model.m)]
    u = [se.Symbol(name) for name in u_names]
    v_exprs = _renamed(v_exprs, model.u_sym, u_names)
    mv = len(v_exprs)
    xi = [se.Symbol(f"xi_{i}") for i in range(model.n + mv)]
    v_sym = [sympy.Symbol(f"xi_{model.n + k}") for k in range(mv)]
    g = _renamed(model._vector_field_of_features(model.x_sym, v_sym), model.x_sym,
                 [f"xi_{i}" for i in range(model.n)])
    if len(g) != model.n:
        raise RuntimeError(f"{model.name}: _vector_field_of_features has {len(g)} entries, expected {model.n}")
    jac, hess = {}, {}
    for k, e in enumerate(v_exprs):
        for j, d, second in _nonzero_derivatives(e, u):
            jac[(k, j)] = d
            hess.update({(k, j, l_): dd for l_, dd in second.items()})
    return xi, g, ControlFeatures(u=u, v=v_exprs, jac=jac, hess=hess)


def check_generatable(model: DynamicsModel) -> None:
    """Raise ValueError naming the model and the culprit if its vector field (or control features) uses a
    function the code generator cannot print (supported: codegen.SUPPORTED_FUNCTIONS and +, −, ×, /,
    powers, constants) or a symbol that is neither a state nor a control (a parameter left symbolic)."""
    exprs = list(model.vector_field())
    features = model.control_features(model.u_sym)
    if features is not None:
        exprs += list(features)
    allowed = set(model.x_sym) | set(model.u_sym)
    for e in exprs:
        e = sympy.sympify(e)
        for fn in sympy.preorder_traversal(e):
            if isinstance(fn, (sympy.Symbol, sympy.Number, sympy.NumberSymbol, sympy.Add, sympy.Mul, sympy.Pow)) or \
                    (isinstance(fn, sympy.Function) and type(fn).__name__.lower() in codegen.SUPPORTED_FUNCTIONS):
                continue
            raise ValueError(f"model {model.name!r}: its vector field uses {type(fn).__name__} ({fn}), which the "
                                 f"code generator does not support; supported functions: "
                                 f"{', '.join(codegen.SUPPORTED_FUNCTIONS)} (and +, -, *, /, powers, constants)")
        unknown = sorted(str(s) for s in e.free_symbols - allowed)
        if unknown:
            raise ValueError(f"model {model.name!r}: its vector field has symbols {unknown} that are neither states "
                             f"{[str(s) for s in model.x_sym]} nor controls {[str(s) for s in model.u_sym]}")


def taylor_terms(model: DynamicsModel, order: int, with_hessians: bool = True,
                 use_features: bool = True) -> TaylorTerms:
    """Ψ_1..Ψ_order of eq. (13) with Jacobians (and, optionally, Hessians) w.r.t. ξ = [x, u]
    (ξ = [x, v] when the model has control features and `use_features`)."""
    check_generatable(model)
    n, m = model.n, model.m
    feat = feature_symbols(model) if use_features else None
    if feat is not None:
        xi, f, features = feat
    else:
        (xi, f), features = augmented_symbols(model), None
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
            for a, da, second in _nonzero_derivatives(e, xi, with_hessians):
                jac[(q, i, a)] = da
                hess.update({(q, i, a, b): dab for b, dab in second.items()})
        prev = cur
    return TaylorTerms(n=n, m=m, order=order, xi=xi, f=f, psi=psi, jac=jac, hess=hess, features=features)
