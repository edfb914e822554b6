"""Turn lists of symengine expressions into straight-line numpy or C code (after CSE).

One printer serves both languages, so the numpy reference and the compiled kernel are printed from
the same common-subexpression-eliminated program and differ only in syntax.
"""
from __future__ import annotations

import symengine as se

_FUNCS = {"sin", "cos", "tan", "exp", "log", "sqrt", "asin", "acos", "atan", "sinh", "cosh", "tanh"}


class Printer:
    """Prints a symengine expression as numpy (lang='py') or C99 (lang='c') source."""

    def __init__(self, lang: str, names: dict):
        if lang not in ("py", "c"):
            raise ValueError(f"lang must be 'py' or 'c', got {lang!r}")
        self.lang = lang
        self.names = names  # symbol → variable name in the generated code

    def number(self, e) -> str:
        v = float(e)
        s = repr(v)
        return f"({s})" if v < 0 else s

    def func(self, name: str) -> str:
        return f"np.{name}" if self.lang == "py" else name

    def __call__(self, e) -> str:
        if isinstance(e, se.Symbol):
            return self.names[e]
        if e.is_Number:
            return self.number(e)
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
                if 1 <= k <= 4:
                    return "(" + "*".join([b] * k) + ")"
                if -4 <= k <= -1:
                    return "(1.0/(" + "*".join([b] * (-k)) + "))"
            if ex.is_Number and float(ex) == 0.5:
                return f"{self.func('sqrt')}({b})"
            if self.lang == "py":
                return f"({b}**{self(ex)})"
            return f"pow({b}, {self(ex)})"
        name = type(e).__name__.lower()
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


def c_program(fname: str, exprs: list, inputs: list, chunk: int = 100) -> str:
    """A C function `void fname(const double* xi, double* t, double* o)` evaluating `exprs` into o.

    The CSE'd statements are split into small non-inlined functions writing temporaries to the
    scratch array t: one huge basic block makes gcc's register allocator take minutes, small ones
    compile in seconds and run about as fast.
    """
    replacements, reduced = se.cse(exprs)
    names = {s: f"xi[{i}]" for i, s in enumerate(inputs)}
    pr = Printer("c", names)
    stmts = []
    for k, (sym, rhs) in enumerate(replacements):
        stmts.append(f"t[{k}] = {pr(rhs)};")
        names[sym] = f"t[{k}]"
    stmts += [f"o[{j}] = {pr(e)};" for j, e in enumerate(reduced)]
    parts, calls = [], []
    for c0 in range(0, len(stmts), chunk):
        part = f"{fname}_{c0 // chunk}"
        body = "\n".join("    " + s for s in stmts[c0 : c0 + chunk])
        parts.append(f"static __attribute__((noinline)) void {part}(const double* restrict xi, double* restrict t, "
                     f"double* restrict o) {{\n{body}\n}}")
        calls.append(f"    {part}(xi, t, o);")
    n_temps = max(len(replacements), 1)
    header = f"#define {fname.upper()}_NT {n_temps}\n#define {fname.upper()}_NO {len(reduced)}"
    driver = f"static void {fname}(const double* xi, double* t, double* o) {{\n" + "\n".join(calls) + "\n}"
    return "\n\n".join([header] + parts + [driver]) + "\n"
