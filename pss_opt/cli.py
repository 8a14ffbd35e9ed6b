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


def _problem_or_exit(name: str):
    from .problem import load_problem

    return load_problem(name)


def _learn(args) -> None:
    from .learn import learn

    problem = _problem_or_exit(args.problem)
    schema = learn(problem, seed=args.seed, runs=args.runs, n_jobs=args.jobs,
                   progress=not args.quiet)
    out = Path(args.out or f"{problem.name}.schema")
    schema.save(out)
    modes = schema.modes
    print(f"{problem.name}: {schema.exploration_steps} exploration steps, "
          f"{len(modes.groups)} groups {list(modes.groups)}, {len(modes.modes)} modes "
          f"{list(modes.modes)}, {len(schema.boundaries)} boundaries; wrote {out}")


def _validate_kinematics(args) -> None:
    from .learn import BodySchema, learn
    from .validate import kinematics

    problem = _problem_or_exit(args.problem)
    schema = (BodySchema.load(args.schema) if args.schema
              else learn(problem, seed=args.seed, runs=args.runs, n_jobs=args.jobs,
                    progress=not args.quiet))
    print(kinematics(schema, problem, n=args.n, seed=args.seed))


def _reproduce(args) -> None:
    from .problem import problem_names
    from .reproduce import reproduce

    names = problem_names() if args.problem == "all" else [args.problem]
    for name in names:
        report = reproduce(name, seed=args.seed, runs=args.runs, n_jobs=args.jobs,
                           out_dir=args.out)
        done = sum(bool(t["success"]) for t in report["tasks"])
        print(f"{report['problem']}: {done}/{len(report['tasks'])} tasks succeeded, "
              f"{report['exploration_steps']} exploration steps, learning "
              f"{report['timings']['learn_s']:.1f} s; wrote {Path(args.out) / report['problem']}")
        for task in report["tasks"]:
            error = task["final_error"]
            print(f"  {task['name']:<20} {'ok' if task['success'] else 'FAILED':<7} "
                  + (f"error {error:.3f} in {task['steps']} steps" if error is not None
                     else task.get("error", "not planned")))


def _jobs(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-j", "--jobs", type=int, default=1,
                        help="processes exploring the runs at once (-1: one per CPU; "
                             "the schema does not depend on it)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pss-opt", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    show = sub.add_parser("show", help="draw a problem's world (arm, hand, objects, floor)")
    show.add_argument("problem", help="a problem name in problems/, a TOML path, or 'all'")
    show.add_argument("--out", help="output file, or folder for 'all' (default: <name>.png)")
    show.add_argument("--seed", type=int, default=0)
    show.set_defaults(func=_show)

    learn = sub.add_parser("learn", help="explore a problem's world and save the learned schema")
    learn.add_argument("problem", help="a problem name in problems/ or a TOML path")
    learn.add_argument("--seed", type=int, default=0)
    learn.add_argument("--runs", type=int, default=None,
                       help="independent explorations learned together (default: the "
                            "problem file's schedule.runs)")
    _jobs(learn)
    learn.add_argument("--out", help="schema file to write (default: <name>.schema)")
    learn.add_argument("--quiet", action="store_true", help="no progress bar")
    learn.set_defaults(func=_learn)

    check = sub.add_parser("validate-kinematics",
                           help="learned θ ↔ hand maps against Pinocchio's kinematics")
    check.add_argument("problem", help="a problem name in problems/ or a TOML path")
    check.add_argument("--schema", help="a saved schema (default: learn one now)")
    check.add_argument("--seed", type=int, default=0)
    check.add_argument("--runs", type=int, default=None,
                       help="without --schema: independent explorations learned together "
                            "(default: the problem file's schedule.runs)")
    _jobs(check)
    check.add_argument("-n", type=int, default=1000, help="random configurations to test")
    check.add_argument("--quiet", action="store_true", help="no progress bar")
    check.set_defaults(func=_validate_kinematics)

    rep = sub.add_parser("reproduce", help="learn a paper setting and run its tasks; writes "
                                           "<out>/<case>/report.json and figures")
    rep.add_argument("problem", help="case1, case2, case3, a TOML path, or 'all'")
    rep.add_argument("--seed", type=int, default=0)
    rep.add_argument("--runs", type=int, default=None,
                     help="independent explorations learned together (default: the problem "
                          "file's schedule.runs; 1 explores as much as the paper)")
    _jobs(rep)
    rep.add_argument("--out", default="out", help="output folder (default: out)")
    rep.set_defaults(func=_reproduce)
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
