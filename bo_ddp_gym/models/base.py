"""The common shape of a dynamics model: names, a symbolic vector field, bounds and paper defaults.

A model is written once and used everywhere: the integrators generate their numeric code from
`vector_field()`, the environments and the planner read bounds, start and target from it.
"""
from __future__ import annotations

import dataclasses
import hashlib
from typing import Any, ClassVar, Sequence

import numpy as np
import sympy


@dataclasses.dataclass(frozen=True)
class NoParams:
    """The parameters of a model that has none."""


class DynamicsModel:
    """A continuous-time control system dx/dt = f(x, u) with u held constant over a step.

    The contract a model (yours or the package's) fulfils — see docs/byo_model.md for a complete example:

    - `name` (str): used in cache file names (made safe) and titles; `state_names`, `control_names`:
      tuples of distinct identifiers, the symbols of x and u.
    - `Params`: a **frozen** dataclass of the physical constants (enforced: a non-frozen one is a
      TypeError, because the generated kernels are keyed by the parameter values and must not go stale);
      `Model(k=2.0)` overrides a field, `Model(params)` takes a whole instance. A model without constants
      may leave the default `NoParams`.
    - `_vector_field(x, u) -> list`: f as n sympy expressions of the symbols `x`, `u` (read constants from
      `self.params`, as `sympy.Float`s). Allowed: +, −, ×, /, powers, numeric constants and the functions
      in `bo_ddp_gym.integrators.codegen.SUPPORTED_FUNCTIONS`; anything else (Abs, sign, Max, …) is a
      ValueError at build time naming the model and the function. f must be smooth where it is used:
      derivatives that are not finite there (sqrt or log at 0) raise when the flow meets them.
    - `x_start`, `x_target` (n,), `u_lower`, `u_upper` (m,): properties with the default task's start and
      target and the control box; optional `u_ref` (m,) (the energy term's reference, default 0) and
      `control_features` (see below).
    - optional `draw(ax, path, target)`: draws the model's own picture on a matplotlib axes for
      `render_mode="rgb_array"` (otherwise a generic view: the x-y(-z) path when the states are named
      x, y [, z], else the states over the steps).
    """

    Params: ClassVar[type] = NoParams

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    control_names: ClassVar[tuple[str, ...]]

    def __init__(self, params: Any = None, **overrides: Any) -> None:
        self._check_contract()
        if params is None:
            params = self.Params()
        if not isinstance(params, self.Params):
            raise TypeError(f"params must be a {self.Params.__name__}, got {type(params).__name__}")
        if overrides:
            names = {f.name for f in dataclasses.fields(self.Params)}
            unknown = sorted(set(overrides) - names)
            if unknown:
                raise TypeError(f"unknown parameter(s) {unknown} for {self.name}; known: {sorted(names)}")
            params = dataclasses.replace(params, **overrides)
        self.params = params
        self.x_sym = tuple(sympy.Symbol(s, real=True) for s in self.state_names)
        self.u_sym = tuple(sympy.Symbol(s, real=True) for s in self.control_names)
        self._f_sym: sympy.Matrix | None = None

    @classmethod
    def _check_contract(cls) -> None:
        """TypeError/ValueError naming what a model class lacks (see the class docstring)."""
        who = cls.__name__
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not name:
            raise TypeError(f"{who}.name must be a non-empty string, got {name!r}")
        for attr in ("state_names", "control_names"):
            names = getattr(cls, attr, None)
            if not isinstance(names, (tuple, list)) or not names or not all(isinstance(s, str) and s.isidentifier()
                                                                            for s in names):
                raise TypeError(f"{who}.{attr} must be a non-empty tuple of identifiers, got {names!r}")
            if len(set(names)) != len(names):
                raise ValueError(f"{who}.{attr} has repeated names: {names!r}")
        if set(cls.state_names) & set(cls.control_names):
            raise ValueError(f"{who}: state and control names overlap: {sorted(set(cls.state_names) & set(cls.control_names))}")
        params = getattr(cls, "Params", None)
        if not (isinstance(params, type) and dataclasses.is_dataclass(params) and params.__dataclass_params__.frozen):
            raise TypeError(f"{who}.Params must be a frozen dataclass (@dataclasses.dataclass(frozen=True)): the "
                            "generated kernels are keyed by the parameter values, so they must not change after a "
                            f"flow is built; got {params!r}")
        if cls._vector_field is DynamicsModel._vector_field:
            raise TypeError(f"{who} must implement _vector_field(self, x, u) returning n sympy expressions")

    # --- sizes -----------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def m(self) -> int:
        """Number of controls (without τ)."""
        return len(self.control_names)

    # --- dynamics --------------------------------------------------------------------------
    def _vector_field(self, x: Sequence[sympy.Symbol], u: Sequence[sympy.Symbol]) -> list:
        raise NotImplementedError

    def control_features(self, u: Sequence[sympy.Expr]) -> list | None:
        """Optional smooth reparametrization v(u) of the controls with f(x, u) = g(x, v(u)), or None.

        A model whose f depends on u only through a few simple features (the quadcopter: f is affine
        in w_i = u_i²) returns them here and implements `_vector_field_of_features(x, v)`. The Taylor
        code is then generated in (x, v), where it is much smaller, and the derivatives are carried
        back to u by the chain rule (`bo_ddp_gym.integrators`). None means v = u.
        """
        return None

    def _vector_field_of_features(self, x: Sequence[sympy.Symbol], v: Sequence[sympy.Symbol]) -> list:
        """g(x, v) with f(x, u) = g(x, v(u)); only models that define `control_features` implement it."""
        raise NotImplementedError

    def vector_field(self) -> sympy.Matrix:
        """f(x, u) as an (n, 1) sympy Matrix in the symbols `x_sym`, `u_sym`."""
        if self._f_sym is None:
            f = sympy.Matrix(self._vector_field(self.x_sym, self.u_sym))
            if f.shape != (self.n, 1):
                raise RuntimeError(f"{self.name}: vector field has shape {f.shape}, expected ({self.n}, 1)")
            self._f_sym = f
        return self._f_sym

    def cache_key(self) -> str:
        """A hash of everything that determines generated code: the vector field with parameters in."""
        text = f"{type(self).__name__}|{self.state_names}|{self.control_names}|{sympy.srepr(self.vector_field())}"
        features = self.control_features(self.u_sym)
        if features is not None:
            text += "|" + sympy.srepr(sympy.Matrix(features))
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    # --- paper defaults (subclasses override) ----------------------------------------------
    @property
    def x_start(self) -> np.ndarray:
        """Default start state, shape (n,)."""
        raise NotImplementedError

    @property
    def x_target(self) -> np.ndarray:
        """Default target state, shape (n,)."""
        raise NotImplementedError

    @property
    def u_lower(self) -> np.ndarray:
        """Lower control bound, shape (m,)."""
        raise NotImplementedError

    @property
    def u_upper(self) -> np.ndarray:
        """Upper control bound, shape (m,)."""
        raise NotImplementedError

    @property
    def u_ref(self) -> np.ndarray:
        """Control reference of the energy term (u − u_ref)ᵀ(u − u_ref)·τ; zero unless overridden."""
        return np.zeros(self.m)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.params == self.params  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self), self.params))

    def __getstate__(self) -> dict:
        return {"params": self.params}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["params"])
