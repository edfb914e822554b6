"""What was tried for issue 19: the zoo of benchmarks/zoo.py under other solver settings, side by side.

    python benchmarks/zoo_variants.py [--systems ...] [--out results/zoo]

Every variant solves every case of the zoo (against the IPOPT references that `benchmarks/zoo.py` cached
in results/zoo/nlp; run it first) and is scored by the same target. Variants: the defaults; the old
defaults (one start from τ_max/2, no saddle break); one start with the saddle break; the interior-point
stages first at every ratio (barrier "on"); iLQR (second_order=False: no V_x·F_zz, so Q_ûû stays PSD);
Marquardt's scaled regularization. Writes variants.json and variants.md.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.zoo import RATIOS, SYSTEMS, _key, best_nlp, make_case, meets_target  # noqa: E402

VARIANTS = {
    "defaults": {},
    "old defaults (one start, no saddle break)": {"tau_starts": (), "saddle_offset": 0.0},
    "one start + saddle break": {"tau_starts": ()},
    "interior-point stages first (barrier on)": {"barrier": "on"},
    "iLQR (second_order=False)": {"second_order": False},
    "scaled regularization": {"regularization": "scaled"},
}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", nargs="+", choices=list(SYSTEMS), default=list(SYSTEMS))
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "zoo")
    args = parser.parse_args(argv)
    from bo_ddp_gym import TaylorFlow
    from planners.problem import Problem
    from planners.solver import solve

    rows, flows = [], {}
    for system in args.systems:
        for ratio in RATIOS:
            for case in ("A", "B"):
                ref_path = args.out / "nlp" / f"{_key(system, ratio, case)}.json"
                if not ref_path.exists():
                    print(f"{_key(system, ratio, case)}: no IPOPT reference (run benchmarks/zoo.py first); skipped")
                    continue
                J_ref = best_nlp(json.loads(ref_path.read_text()))[1]["J"]
                task = make_case(system, ratio, case)
                flows.setdefault(system, TaylorFlow(task.model, order=4))
                problem = Problem(task, flows[system])
                row = {"system": system, "ratio": ratio, "case": case, "J_ipopt": J_ref, "variants": {}}
                for name in args.variants:
                    plan = solve(problem, **VARIANTS[name])
                    row["variants"][name] = {"J": plan.cost, "gap": plan.cost / J_ref - 1, "iterations": plan.iterations,
                                             "converged": plan.converged}
                rows.append(row)
                print(f"{_key(system, ratio, case):28s} " + " | ".join(
                    f"{100 * v['gap']:+.2f} % {v['iterations']}{'' if v['converged'] else ' NC'}"
                    for v in row["variants"].values()), flush=True)
    summary = {}
    for name in args.variants:
        met = [meets_target(r["ratio"], r["variants"][name]["gap"], r["variants"][name]["converged"]) for r in rows]
        finite = [r["variants"][name]["iterations"] for r in rows if not math.isinf(r["ratio"])]
        gaps = [r["variants"][name]["gap"] for r in rows]
        summary[name] = {"met": int(sum(met)), "cases": len(rows), "median_iterations_finite": float(np.median(finite)),
                         "worst_gap": float(max(gaps)), "cases_above_1pct": int(sum(g > 0.01 for g in gaps))}
    (args.out / "variants.json").write_text(json.dumps({"variants": {k: VARIANTS[k] for k in args.variants},
                                                         "summary": summary, "rows": rows}, indent=1, default=list))
    lines = ["| solver setting | cases at the target | cases > 1 % above IPOPT | worst gap | median iterations (finite ratios) |",
             "|---|---|---|---|---|"]
    for name, s in summary.items():
        lines.append(f"| {name} | {s['met']} of {s['cases']} | {s['cases_above_1pct']} | {100 * s['worst_gap']:+.1f} % | "
                     f"{s['median_iterations_finite']:g} |")
    (args.out / "variants.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return summary


if __name__ == "__main__":
    main()
