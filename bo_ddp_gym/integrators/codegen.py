"""Turn lists of symengine expressions into straight-line numpy or C code (after CSE).

One printer serves both languages, so the numpy reference and the compiled kernel are printed from
the same common-subexpression-eliminated program and differ only in syntax.
"""
from __future__ import annotations

import symengine as se

_FUNCS = {"sin", "cos", "tan", "exp", "log", "sqrt", "asin", "acos", "atan", "sinh", "cosh", "tanh"}
SUPPORTED_FUNCTIONS = tuple(sorted(_FUNCS))  # besides +, −, ×, /, powers and numeric constants (pi, E)


class Printer:
    """Prints a symengine expression as numpy (lang='py') or C99 (lang='c') source."""

    def __init__(self, lang: str, names: dict, vector: bool = False):
        if lang not in ("py", "c"):
            raise ValueError(f"lang must be 'py' or 'c', got {lang!r}")
        self.lang = lang
        self.names = names  # symbol → variable name in the generated code
        self.vector = vector  # C on GCC vector types: functions become the lane-wise v_* helpers

    def number(self, e) -> str:
        v = float(e)
        s = repr(v)
        return f"({s})" if v < 0 else s

    def func(self, name: str) -> str:
        if self.lang == "py":
            return f"np.{name}"
        return f"v_{name}" if self.vector else name

    def __call__(self, e) -> str:
        if isinstance(e, se.Symbol):
            return self.names[e]
        if e.is_Number or not e.free_symbols:   # a constant such as sqrt(2) or sin(1): its value (the vector
            return self.number(e)               # helpers take vectors, so v_sqrt(2.0) would not compile)
        if isinstance(e, se.Add):
            return "(" + " + ".join(self(a) for a in e.args) + ")"
        if isinstance(e, se.Mul):
            num, den = [], []
            for a in e.args:
                if isinstance(a, se.Pow) and a.args[1].is_Number and float(a.args[1]) < 0:
                    den.append(se.Pow(a.args[0], -a.args[1]))
                else:
                    num.append(a)
            top = "*".join(self(a) for a in num) if num else "1.0"
            if not den:
                return "(" + top + ")"
            return "(" + top + "/(" + "*".join(self(a) for a in den) + "))"
        if isinstance(e, se.Pow):
            base, ex = e.args
            b = self(base)
            if ex.is_Integer:
                k = int(ex)
                if 1 <= k <= 8:
                    return "(" + "*".join([b] * k) + ")"
                if -8 <= k <= -1:
                    return "(1.0/(" + "*".join([b] * (-k)) + "))"
            if ex.is_Number and float(ex) == 0.5:
                return f"{self.func('sqrt')}({b})"
            if self.lang == "py":
                return f"({b}**{self(ex)})"
            return f"{self.func('pow')}({b}, {self(ex)})"
        name = type(e).__name__.lower()
        if name not in _FUNCS and not e.free_symbols:  # numeric constants: pi, E
            return self.number(e)
        if name in _FUNCS:
            return f"{self.func(name)}({self(e.args[0])})"
        raise NotImplementedError(f"cannot print {type(e).__name__}: {e}")


def straight_line(exprs: list, inputs: list, lang: str) -> tuple[list[str], list[str]]:
    """CSE `exprs` and print them: (statements defining temporaries, one expression per output).

    `inputs` are the symbols the generated code receives as variables named like the symbols.
    """
    replacements, reduced = se.cse(exprs)
    names = {s: str(s) for s in inputs}
    pr = Printer(lang, names)
    lines = []
    for k, (sym, rhs) in enumerate(replacements):
        names[sym] = f"t{k}"
        lines.append((f"t{k}", pr(rhs)))
    outs = [pr(e) for e in reduced]
    if lang == "c":
        stmts = [f"const double {lhs} = {rhs};" for lhs, rhs in lines]
    else:
        stmts = [f"{lhs} = {rhs}" for lhs, rhs in lines]
    return stmts, outs


def _slots(replacements: list, reduced: list) -> list[int]:
    """A scratch slot for every CSE temporary, reusing the slot of a temporary after its last use:
    the scratch array then stays small enough for the L1 cache."""
    index = {sym: k for k, (sym, _) in enumerate(replacements)}
    last = [k for k in range(len(replacements))]
    stmts = [rhs for _, rhs in replacements] + list(reduced)
    for pos, e in enumerate(stmts):
        for sym in e.free_symbols:
            k = index.get(sym)
            if k is not None:
                last[k] = max(last[k], pos)
    ends: dict[int, list[int]] = {}
    for k, pos in enumerate(last):
        ends.setdefault(pos, []).append(k)
    free: list[int] = []
    slots = [0] * len(replacements)
    n_slots = 0
    for k in range(len(replacements)):
        for dead in ends.get(k, []):  # read for the last time by this very statement
            if dead != k:
                free.append(slots[dead])
        if free:
            slots[k] = free.pop()
        else:
            slots[k], n_slots = n_slots, n_slots + 1
        if last[k] == k:  # never read again (cannot happen after CSE, harmless)
            free.append(slots[k])
    return slots


VECTOR_HELPERS = """/* lanes of the vector kernels: one batch element per lane */
typedef double vd __attribute__((vector_size(8 * LANES)));
#define V_UNARY(name) static inline vd v_##name(vd a) { vd r; for (int l = 0; l < LANES; ++l) r[l] = name(a[l]); return r; }
V_UNARY(sin) V_UNARY(cos) V_UNARY(tan) V_UNARY(exp) V_UNARY(log) V_UNARY(sqrt) V_UNARY(asin) V_UNARY(acos)
V_UNARY(atan) V_UNARY(sinh) V_UNARY(cosh) V_UNARY(tanh)
static inline vd v_pow(vd a, double e) { vd r; for (int l = 0; l < LANES; ++l) r[l] = pow(a[l], e); return r; }
"""


def c_program(fname: str, exprs: list, inputs: list, chunk: int = 100, vector: bool = False) -> str:
    """A C function `void fname(const double* xi, double* t, double* o)` evaluating `exprs` into o.

    The CSE'd statements are split into small non-inlined functions writing temporaries to the
    scratch array t: one huge basic block makes gcc's register allocator take minutes, small ones
    compile in seconds and run about as fast. With `vector`, the arrays hold `vd` vectors (see
    VECTOR_HELPERS) and one call evaluates LANES batch elements at once.
    """
    replacements, reduced = se.cse(exprs)
    slots = _slots(replacements, reduced)
    names = {s: f"xi[{i}]" for i, s in enumerate(inputs)}
    pr = Printer("c", names, vector=vector)

    def value(e) -> str:  # a constant assigned to a vector needs an explicit broadcast
        return f"((vd){{0}} + {pr(e)})" if vector and not e.free_symbols else pr(e)

    stmts = []
    for k, (sym, rhs) in enumerate(replacements):
        stmts.append(f"t[{slots[k]}] = {value(rhs)};")
        names[sym] = f"t[{slots[k]}]"
    stmts += [f"o[{j}] = {value(e)};" for j, e in enumerate(reduced)]
    ty = "vd" if vector else "double"
    parts, calls = [], []
    for c0 in range(0, len(stmts), chunk):
        part = f"{fname}_{c0 // chunk}"
        body = "\n".join("    " + s for s in stmts[c0 : c0 + chunk])
        parts.append(f"static __attribute__((noinline)) void {part}(const {ty}* restrict xi, {ty}* restrict t, "
                     f"{ty}* restrict o) {{\n{body}\n}}")
        calls.append(f"    {part}(xi, t, o);")
    n_temps = max(max(slots, default=0) + 1, 1)
    header = f"#define {fname.upper()}_NT {n_temps}\n#define {fname.upper()}_NO {len(reduced)}"
    driver = (f"static void {fname}(const {ty}* xi, {ty}* t, {ty}* o) {{\n" + "\n".join(calls) + "\n}")
    return "\n\n".join([header] + parts + [driver]) + "\n"
