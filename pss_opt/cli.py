"""The ``pss-opt`` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import PssError

__all__ = ["main"]


def _show(args) -> None:
    from .problem import load_problem, problem_names
    from .viz import save_world_figure

    names = problem_names() if args.problem == "all" else [args.problem]
    for name in names:
        problem = load_problem(name)
        if args.out is None:
            out = Path(f"{problem.name}.png")
        elif args.problem == "all" or Path(args.out).suffix == "":
            out = Path(args.out) / f"{problem.name}.png"
        else:
            out = Path(args.out)
        path = save_world_figure(problem.make_world(seed=args.seed), out)
        print(f"{problem.name}: wrote {path}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pss-opt", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    show = sub.add_parser("show", help="draw a problem's world (arm, hand, objects, floor)")
    show.add_argument("problem", help="a problem name in problems/, a TOML path, or 'all'")
    show.add_argument("--out", help="output file, or folder for 'all' (default: <name>.png)")
    show.add_argument("--seed", type=int, default=0)
    show.set_defaults(func=_show)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except PssError as exc:
        print(f"pss-opt: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
