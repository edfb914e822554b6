"""The `bo-ddp` command line."""
from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bo-ddp", description="BO-DDP planning over bo_ddp_gym models")
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="generate and compile the Taylor-flow kernels of a model")
    build.add_argument("model", choices=["car", "quadcopter", "cartpole"])
    build.add_argument("--order", type=int, default=4)
    args = parser.parse_args(argv)
    if args.command == "build":
        import time

        from bo_ddp_gym import TaylorFlow, make_model

        t0 = time.perf_counter()
        flow = TaylorFlow(make_model(args.model), order=args.order)
        print(f"{flow!r}: {'built' if flow.built_now else 'loaded from cache'} in {time.perf_counter() - t0:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
