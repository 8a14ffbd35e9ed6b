"""Solver comparisons on the paper's own problems and on synthetic size sweeps.

Every optimisation problem of :mod:`pss_opt.opt` has several named solvers. This module
runs them side by side on the same :class:`Instance` objects and gathers, per instance
and solver, the median wall time, the objective, the status and the difference of the
solution to a reference solver's::

    from pss_opt.opt import compare as cmp
    instances = cmp.learned_instances("svm", schema, label="case1")
    table = cmp.compare(instances)          # every available solver, default one first
    print(table.to_markdown())
    table.plot_time_vs_size(ax)             # on cmp.synthetic_instances("svm", sizes)
    table.plot_solutions(instances[0].name, ax)

One implementation serves the four problems; what differs is kept in a small private
table per problem: the solve function, which result attribute holds the
:class:`~pss_opt.opt.SolveInfo`, the solution vector compared across solvers (in the
problem's own units), the instance builders and the picture of a solution.

=============  ==========================================================================
problem        solution compared (max-abs difference to the reference)
=============  ==========================================================================
``svm``        F(x) at the instance's samples (Eq. 3.10)
``contour``    the node positions q_c (Eq. 3.18)
``ellipsoid``  the centre and the semi-axis matrix M^(-1/2) (Eq. 3.39), lengths
``keep_step``  the step Δ (Eq. 3.44)
=============  ==========================================================================

The SVM has two dual problems (``fit_svm(formulation=)``): the paper's LSVM dual and
libsvm's C-SVC dual. By default each solver solves its own, the LSVM dual for all but
``sklearn`` (libsvm), which solves the C-SVC: such a table compares *different* problems,
and its ``formulation`` column says which one each row solved. Instances built with
``formulation="c-svc"`` compare every solver of that problem on the same problem (solvers
that do not solve it are left out by default)::

    same = cmp.compare(cmp.synthetic_instances("svm", sizes, formulation="c-svc"))

Instances come from a learned :class:`~pss_opt.BodySchema` (:func:`learned_instances`:
boundary data B_ij, boundary curves, reachable-region databases, linearised boundary rows)
or from seeded synthetic generators (:func:`synthetic_instances`). A schema is read through
its attributes only, so this module does not import :mod:`pss_opt.learn`.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from ..errors import InvalidInputError, SolverError, UnknownNameError
from ._base import PROBLEMS, SolveInfo, Status, available_solvers
from .contour import fit_contour
from .ellipsoid import min_volume_ellipsoid
from .keep_step import BoundaryRows, keep_step
from .svm import FORMULATIONS, fit_svm, formulations

__all__ = ["Instance", "Row", "ComparisonTable", "compare", "learned_instances",
           "executed_instances", "synthetic_instances"]


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class Instance:
    """One problem to hand to every solver.

    Attributes
    ----------
    problem : str
        ``"svm"``, ``"contour"``, ``"ellipsoid"`` or ``"keep_step"``.
    name : str
        Unique within a comparison, e.g. ``"case1 F_01"``.
    size : int
        The instance's size for time-vs-size plots: samples m (svm), nodes L (contour),
        points n (ellipsoid), boundary rows r (keep_step).
    args : tuple
        Positional arguments of the problem's function (``fit_svm(X, labels)``,
        ``fit_contour(svm, fixed, nodes0)``, ``min_volume_ellipsoid(points)``,
        ``keep_step(desired, rows)``).
    options : mapping
        Its keyword arguments other than ``solver`` (σ_s, ν and, if set, the SVM's
        ``formulation``; α_ext and α_int; ``max_step``).
    view : ndarray or None
        For pictures of SVM boundaries in more than two coordinates: the values at which
        the coordinates after the first two are held (a level y_(b)^(ℓ), Eq. 3.32).
    """

    problem: str
    name: str
    size: int
    args: tuple = field(repr=False)
    options: Mapping[str, Any] = field(default_factory=dict, repr=False)
    view: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True, eq=False)
class Row:
    """How one solver did on one instance.

    Attributes
    ----------
    instance, size : the instance's name and size.
    solver : the solver's name.
    seconds : median wall time of one call (validation included).
    objective : the solver's objective (``SolveInfo.objective``; NaN on failure).
    status : the shared status; a failure's status comes from its :class:`SolverError`.
    difference : max-abs difference of the solution to the reference solver's (module
        table), NaN when either failed.
    iterations : iterations of the (last) call.
    calls : the timed calls the median is taken over (one after a failure).
    detail : the raw status, or the failure's message.
    solution : the returned object (KernelSVM, BoundaryCurve, Ellipsoid, Step), or None.
    formulation : the problem the solver solved where a problem has several (svm:
        ``"lsvm"`` or ``"c-svc"``), else "".
    """

    instance: str
    size: int
    solver: str
    seconds: float
    objective: float
    status: Status
    difference: float
    iterations: int
    calls: int
    detail: str = field(repr=False)
    solution: Any = field(default=None, repr=False)
    formulation: str = ""

    @property
    def ok(self) -> bool:
        return self.status is Status.OPTIMAL


_COLUMNS = ("instance", "size", "solver", "formulation", "seconds", "objective", "status",
            "difference", "iterations", "calls", "detail")


@dataclass(frozen=True, eq=False)
class ComparisonTable:
    """Rows of a solver comparison, in (instance, solver) order.

    Attributes
    ----------
    problem : the problem compared.
    reference : the solver the ``difference`` column is measured against.
    instances : the instances, in order.
    rows : one :class:`Row` per instance and solver.
    """

    problem: str
    reference: str
    instances: tuple[Instance, ...] = field(repr=False)
    rows: tuple[Row, ...] = field(repr=False)

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self):
        return iter(self.rows)

    def __repr__(self) -> str:
        return (f"ComparisonTable(problem={self.problem!r}, reference={self.reference!r}, "
                f"instances={len(self.instances)}, solvers={list(self.solvers)})")

    @property
    def solvers(self) -> tuple[str, ...]:
        """The solvers compared, in order."""
        return tuple(dict.fromkeys(r.solver for r in self.rows))

    def column(self, name: str) -> np.ndarray:
        """One column over all rows as an array (``status`` as the status names)."""
        if name not in _COLUMNS:
            raise UnknownNameError("column", name, _COLUMNS)
        values = [getattr(r, name) for r in self.rows]
        if name == "status":
            values = [v.name for v in values]
        return np.array(values)

    def select(self, *, instance: str | Sequence[str] | None = None,
               solver: str | Sequence[str] | None = None) -> ComparisonTable:
        """The rows of some instances and/or solvers (names or sequences of names)."""
        def wanted(choices, kind):
            if choices is None:
                return None
            names = {choices} if isinstance(choices, str) else set(choices)
            known = {getattr(r, kind) for r in self.rows}
            if unknown := sorted(names - known):
                raise UnknownNameError(kind, unknown[0], sorted(known))
            return names

        keep_i, keep_s = wanted(instance, "instance"), wanted(solver, "solver")
        rows = tuple(r for r in self.rows if (keep_i is None or r.instance in keep_i)
                     and (keep_s is None or r.solver in keep_s))
        instances = tuple(i for i in self.instances if keep_i is None or i.name in keep_i)
        return ComparisonTable(self.problem, self.reference, instances, rows)

    def row(self, instance: str, solver: str) -> Row:
        """The row of one instance and solver."""
        for r in self.rows:
            if r.instance == instance and r.solver == solver:
                return r
        raise UnknownNameError("(instance, solver)", f"({instance}, {solver})",
                               [f"({r.instance}, {r.solver})" for r in self.rows])

    def instance(self, name: str) -> Instance:
        """The instance called ``name``."""
        for inst in self.instances:
            if inst.name == name:
                return inst
        raise UnknownNameError("instance", name, [i.name for i in self.instances])

    def to_markdown(self, *, detail: bool = False) -> str:
        """The table as GitHub Markdown (time in ms, difference to the reference).

        Where the problem has several formulations (svm), a ``formulation`` column says
        which one each row solved: objectives and differences compare like with like only
        between rows of the same formulation.
        """
        formulated = any(r.formulation for r in self.rows)
        head = (["instance", "size", "solver"] + ["formulation"] * formulated
                + ["time [ms]", "objective", "status", f"diff. to {self.reference}",
                   "iterations", "calls"])
        lines = ["| " + " | ".join(head + ["detail"] * detail) + " |",
                 "|" + "---|" * (len(head) + detail)]
        for r in self.rows:
            cells = ([r.instance, str(r.size), r.solver] + [r.formulation] * formulated
                     + [_fmt(1e3 * r.seconds, ".3g"), _fmt(r.objective, ".8g"), r.status.name,
                        "—" if r.solver == self.reference and r.ok
                        else _fmt(r.difference, ".1e"),
                        str(r.iterations), str(r.calls)])
            cells += [r.detail.replace("|", "/")] * detail
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_markdown()

    def _repr_markdown_(self) -> str:  # Jupyter renders the table
        return self.to_markdown()

    def plot_time_vs_size(self, ax=None, *, xlabel: str | None = None):
        """Median time against instance size per solver, log–log; failures as crosses."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(5, 3.5))
        for colour, solver in zip(_colours(len(self.solvers)), self.solvers):
            rows = sorted((r for r in self.rows if r.solver == solver), key=lambda r: r.size)
            size = np.array([r.size for r in rows])
            ms = np.array([1e3 * r.seconds for r in rows])
            ok = np.array([r.ok for r in rows])
            ax.plot(size, np.where(ok, ms, np.nan), "o-", color=colour, label=solver, ms=4)
            if not ok.all():
                ax.plot(size[~ok], ms[~ok], "x", color=colour, ms=8, mew=2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel or _SPECS[self.problem].size_label)
        ax.set_ylabel("median time [ms]")
        ax.set_title(f"{self.problem}: time vs size (x: not OPTIMAL)", fontsize=9)
        ax.legend(fontsize=7)
        return ax

    def plot_solutions(self, instance: str, ax=None):
        """Every solver's solution of one instance, overlaid (2-D pictures).

        svm: F = 0 of each solver over the first two coordinates (the rest held at
        ``Instance.view``) with the samples; contour: each z(s) over the boundary F = 0;
        ellipsoid: each ellipse with the points; keep_step: each step Δ with the desired d,
        the linearised rows and the step box.
        """
        import matplotlib.pyplot as plt

        inst = self.instance(instance)
        if ax is None:
            _, ax = plt.subplots(figsize=(4.5, 4))
        solutions = {r.solver: r.solution for r in self.rows
                     if r.instance == instance and r.solution is not None}
        colours = dict(zip(self.solvers, _colours(len(self.solvers))))
        _SPECS[self.problem].plot(inst, solutions, colours, ax)
        ax.set_title(f"{self.problem}: {instance}", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        return ax


def _fmt(value: float, spec: str) -> str:
    return "—" if value is None or not np.isfinite(value) else format(value, spec)


def _colours(n: int):
    import matplotlib.pyplot as plt

    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return [cycle[k % len(cycle)] for k in range(n)]


# --------------------------------------------------------------------------- comparing


def compare(instances: Sequence[Instance], *, solvers: Sequence[str] | None = None,
            reference: str | None = None, repeats: int = 3, budget: float = 1.0,
            warmup: bool = True,
            options: Mapping[str, Mapping[str, Any]] | None = None) -> ComparisonTable:
    """Run every solver on every instance of one problem.

    Parameters
    ----------
    instances : sequence of Instance
        All of the same problem, with distinct names.
    solvers : sequence of str, optional
        Default: ``available_solvers(problem)``, the default solver first, without those
        that do not solve the instances' formulation (svm instances built with
        ``formulation="c-svc"`` leave out ``lsvm``).
    reference : str, optional
        The solver the solution differences are measured against; default the first of
        ``solvers``.
    repeats : int
        Calls per (instance, solver); the time is their median.
    budget : float
        Seconds of calls after which a solver stops repeating on an instance (a slow
        solver is timed once). A call that raises :class:`SolverError` is not repeated.
    warmup : bool
        Call each solver once, untimed, on the smallest instance first, so that imports,
        CVXPY's problem compilation and CasADi's graph building are not timed.
    options : mapping, optional
        Per-solver keyword options, e.g. ``{"lsvm": {"max_iter": 10_000}}``.

    Returns
    -------
    ComparisonTable

    Raises
    ------
    InvalidInputError
        No instances, mixed problems, repeated names, a reference outside ``solvers``,
        options that clash with the instances' own or that the solver does not take, a
        solver that does not solve an instance's formulation.
    UnknownNameError
        A solver the problem does not have (or whose packages are not installed).

    Solver *failures* (:class:`SolverError`) are rows with their status, not errors.
    """
    instances = tuple(instances)
    if not instances or not all(isinstance(i, Instance) for i in instances):
        raise InvalidInputError("instances must be a non-empty sequence of Instance "
                                "(from learned_instances or synthetic_instances)")
    problem = instances[0].problem
    if any(i.problem != problem for i in instances):
        raise InvalidInputError(f"instances mix problems {sorted({i.problem for i in instances})}"
                                "; compare one problem at a time")
    names = [i.name for i in instances]
    if len(set(names)) != len(names):
        raise InvalidInputError(f"instance names must be distinct, got {names}")
    spec = _spec(problem)
    given = {} if options is None else options
    if solvers is None:
        solvers = tuple(s for s in available_solvers(problem)
                        if all(spec.solves(s, i, given.get(s, {})) for i in instances))
    solvers = tuple(solvers)
    for s in solvers:
        if s not in available_solvers(problem):
            raise UnknownNameError(f"{problem} solver", s, available_solvers(problem))
        if bad := [i.name for i in instances if not spec.solves(s, i, given.get(s, {}))]:
            raise InvalidInputError(f"{problem} solver {s!r} does not solve the formulation "
                                    f"of instance(s) {bad}; leave it out of solvers")
    reference = solvers[0] if reference is None else reference
    if reference not in solvers:
        raise InvalidInputError(f"reference {reference!r} is not among the solvers {solvers}")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise InvalidInputError(f"repeats must be a positive integer, got {repeats!r}")
    if not (isinstance(budget, int | float) and budget >= 0):
        raise InvalidInputError(f"budget must be a number of seconds >= 0, got {budget!r}")
    options = {} if options is None else {s: dict(o) for s, o in options.items()}
    if unknown := set(options) - set(solvers):
        raise InvalidInputError(f"options given for {sorted(unknown)}, which are not among "
                                f"the solvers {solvers}")
    fixed = {"solver"}.union(*(i.options for i in instances))
    for solver, opts in options.items():
        if clash := sorted(fixed & set(opts)):
            raise InvalidInputError(f"options of {solver!r} set {clash}, which the instances "
                                    "(or compare) already set; build instances with them instead")

    if warmup:
        smallest = min(instances, key=lambda i: i.size)
        for solver in solvers:
            _run(spec, smallest, solver, options.get(solver, {}), 1, 0.0)
    rows = []
    for inst in instances:
        runs = {s: _run(spec, inst, s, options.get(s, {}), repeats, budget)
                for s in solvers}
        ref = runs[reference][0]
        ref_x = None if ref is None else spec.solution(ref, inst)
        for solver, (result, seconds, info, detail, n) in runs.items():
            diff = (float(np.max(np.abs(spec.solution(result, inst) - ref_x)))
                    if result is not None and ref_x is not None else math.nan)
            rows.append(Row(inst.name, inst.size, solver, seconds, info.objective,
                            info.status, diff, info.iterations, n, detail, result,
                            spec.formulation(solver, inst, options.get(solver, {}))))
    return ComparisonTable(problem, reference, instances, tuple(rows))


def _run(spec, inst: Instance, solver: str, options: dict, repeats: int, budget: float):
    """(result or None, median seconds, SolveInfo, detail, calls) of one solver."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        try:
            result = spec.solve(*inst.args, solver=solver, **inst.options, **options)
        except SolverError as exc:
            info = SolveInfo(solver, exc.status, exc.raw_status, math.nan, exc.iterations,
                             exc.seconds)
            return None, time.perf_counter() - start, info, str(exc), 1
        times.append(time.perf_counter() - start)
        if sum(times) > budget:
            break
    info = spec.info(result)
    return result, float(np.median(times)), info, info.raw_status, len(times)


# --------------------------------------------------------------------------- instances


def learned_instances(problem: str, schema, *, label: str = "", seed: int = 0,
                      **options) -> tuple[Instance, ...]:
    """Instances taken from a learned :class:`~pss_opt.BodySchema`.

    svm
        Each boundary's B_ij (Eq. 3.8): samples just before (+1) and just after (−1)
        contact, in the learner's kernel coordinates, with the learned σ_s and ν;
        ``formulation`` (default None: each solver's own) as in
        :func:`~pss_opt.opt.fit_svm`. Boundaries the learner also trains on sustained
        contacts (posed causes, a posed effect, an effect with as many coordinates as its
        cause or held to a line: :mod:`pss_opt.learn.boundary`) give the paper's B_ij
        problem alone.
    contour
        Each fitted 2-D boundary curve z_ij(s) at each level: the learned F_ij, the level
        as the fixed coordinates, and the learned nodes with the interior ones displaced by
        Gaussian noise of ``perturb`` (default 0.2) times the node spacing as the start;
        ``alpha_ext`` (1.0) and ``alpha_int`` (0.3) as in ``fit_boundaries``.
    ellipsoid
        Each reachable-region database D_τ(g_τ) (Eq. 3.34) whose points span their space
        and number at least ``min_points`` (default dim + 2).
    keep_step
        Linearised rows F_ij + ∇F_ij·Δ ≥ ε_b (Eq. 3.44) at up to ``per_boundary``
        (default 4) observed just-before-contact samples of each boundary with F > 0, the
        gradient taken over the cause's coordinates y^(k); ``eps_b`` (default 0.1);
        ``max_step`` (default: the 95 % quantile of the cause's per-step motion in the log);
        and a desired step of 0.5–1 times √dim · max_step pointing at the boundary (−∇F)
        turned by up to ``spread`` (default 60°), the planner's push into contact.
        (These stand in for the rows met while executing a task.)

    Parameters
    ----------
    problem : str
    schema : BodySchema
    label : str
        Prefix of the instance names (e.g. the problem file's name).
    seed : int
        Seeds the random parts (contour starts, keep-step samples and steps).
    **options
        The builder options above.
    """
    build = _spec(problem).learned
    _check_builder_options(build, problem, options)
    prefix = f"{label} " if label else ""
    instances = build(schema, np.random.default_rng(seed), prefix, **options)
    if not instances:
        raise InvalidInputError(f"the schema has no {problem} instance (no boundary, curve or "
                                "database of the kind needed); explore more")
    return tuple(instances)


def synthetic_instances(problem: str, sizes: Sequence[int], *, seed: int = 0,
                        **options) -> tuple[Instance, ...]:
    """A seeded synthetic size sweep.

    svm
        m samples (``size``) uniform in the annulus 0.5 ≤ r ≤ 1.5, +1 outside r = 1 (free)
        and −1 inside (contact), σ_s = ``sigma`` (0.5), ν = ``nu`` (100), ``formulation``
        (default None: each solver's own) as in :func:`~pss_opt.opt.fit_svm`.
    contour
        L nodes (``size``) on the F = 0 circle of an SVM fitted to 300 such samples, the
        arc from 20° to 150°, interior nodes displaced radially by 5 %; α_ext = 1,
        α_int = 0.3.
    ellipsoid
        n points (``size``) of a rotated Gaussian cloud with axes 2 and 0.5.
    keep_step
        r rows (``size``) in ``n_vars`` (2) step variables: ∇F_r in a random direction
        with norm 50–250, ε_r = 0.1, and F_r such that the linearised boundary lies 0.2–1.5
        times ``max_step`` (0.05) from Δ = 0 (which is feasible); a random desired step of
        length 2 · max_step.
    """
    build = _spec(problem).synthetic
    _check_builder_options(build, problem, options)
    sizes = list(sizes)
    if not sizes or any(isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 1
                        for s in sizes):
        raise InvalidInputError(f"sizes must be positive integers, got {sizes}")
    rng = np.random.default_rng(seed)
    return tuple(build(int(size), rng, **options) for size in sizes)


def executed_instances(result, *, label: str = "", most: int = 40) -> list[Instance]:
    """keep_step instances met while executing a task: the mode-keeping QPs a planner
    :class:`~pss_opt.plan.Result` recorded (``result.keep_steps``), at most ``most`` of
    them, evenly spaced over the run."""
    calls = list(result.keep_steps)
    if not calls:
        return []
    chosen = np.unique(np.linspace(0, len(calls) - 1, min(most, len(calls))).astype(int))
    prefix = f"{label} " if label else ""
    return [Instance("keep_step", f"{prefix}step {i}", calls[i][1].n_rows,
                     (calls[i][0], calls[i][1]), {"max_step": calls[i][2]}) for i in chosen]


def _check_builder_options(build: Callable, problem: str, options: Mapping) -> None:
    accepted = [p.name for p in inspect.signature(build).parameters.values()
                if p.kind is p.KEYWORD_ONLY]
    if unknown := sorted(set(options) - set(accepted)):
        raise InvalidInputError(f"unknown option(s) {unknown} for {problem} instances; "
                                f"accepted: {accepted}")


def _level_name(level: np.ndarray) -> str:
    return ", ".join(f"{v:.3g}" for v in np.atleast_1d(level))


# -- svm


def _svm_formulation(formulation) -> dict:
    if formulation is None:
        return {}
    if formulation not in FORMULATIONS:
        raise InvalidInputError(f"formulation must be one of {FORMULATIONS} or None, got "
                                f"{formulation!r}")
    return {"formulation": formulation}


def _svm_learned(schema, rng, prefix, *, formulation: str | None = None) -> list[Instance]:
    out = []
    for b in schema.boundaries:
        X = np.vstack([b.before, b.after])
        labels = np.repeat([1.0, -1.0], [len(b.before), len(b.after)])
        extra = X.shape[1] - 2
        view = None
        if extra > 0:
            view = (np.asarray(b.levels[0], float) if len(b.levels)
                    else np.median(b.before[:, 2:], axis=0))
        if hasattr(b.svm, "transform"):  # the learner's kernel coordinates u = T x
            if view is not None:
                view = b.svm.transform(np.concatenate([X[0, :2], view]))[2:]
            X = b.svm.transform(X)
        out.append(Instance("svm", f"{prefix}F_{b.source}{b.target}", len(X), (X, labels),
                            {"sigma": b.svm.sigma, "nu": b.svm.nu,
                             **_svm_formulation(formulation)}, view))
    return out


def _annulus(m: int, rng) -> tuple[np.ndarray, np.ndarray]:
    angle = rng.uniform(0.0, 2 * np.pi, m)
    radius = np.sqrt(rng.uniform(0.25, 2.25, m))  # uniform in area, 0.5 ≤ r ≤ 1.5
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)]), \
        np.where(radius > 1.0, 1.0, -1.0)


def _svm_synthetic(size, rng, *, sigma: float = 0.5, nu: float = 100.0,
                   formulation: str | None = None) -> Instance:
    X, labels = _annulus(size, rng)
    return Instance("svm", f"annulus m={size}", size, (X, labels),
                    {"sigma": sigma, "nu": nu, **_svm_formulation(formulation)})


def _svm_formulation_of(solver: str, inst: Instance, options: Mapping) -> str:
    """The SVM dual ``solver`` solves on ``inst`` with ``options``: the one asked for by
    either, else the solver's own."""
    return (options.get("formulation") or inst.options.get("formulation")
            or formulations(solver)[0])


# -- contour


def _contour_learned(schema, rng, prefix, *, perturb: float = 0.2, alpha_ext: float = 1.0,
                     alpha_int: float = 0.3) -> list[Instance]:
    out = []
    for b in schema.boundaries:
        for level, curve in zip(b.levels, b.curves):
            if not hasattr(curve, "energy"):  # a PolylineCurve: no contour problem
                continue
            nodes0 = np.array(curve.nodes)
            spacing = float(np.mean(np.linalg.norm(np.diff(nodes0, axis=0), axis=1)))
            nodes0[1:-1] += rng.normal(scale=perturb * spacing, size=nodes0[1:-1].shape)
            out.append(Instance("contour", f"{prefix}z_{b.source}{b.target} at "
                                f"{_level_name(level)}", len(nodes0),
                                (b.svm, np.asarray(level, float), nodes0),
                                {"alpha_ext": alpha_ext, "alpha_int": alpha_int}))
    return out


@lru_cache(maxsize=4)
def _ring_svm(seed: int):
    X, labels = _annulus(300, np.random.default_rng(seed))
    return fit_svm(X, labels, sigma=0.5, nu=100.0)


def _contour_synthetic(size, rng) -> Instance:
    if size < 3:
        raise InvalidInputError(f"a contour needs at least 3 nodes, got size {size}")
    svm = _ring_svm(0)
    angle = np.linspace(np.radians(20), np.radians(150), size)
    radius = _ring_radius(svm, angle)
    radius[1:-1] *= 1.0 + 0.05 * rng.standard_normal(size - 2)
    nodes0 = radius[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    return Instance("contour", f"ring L={size}", size, (svm, np.zeros(0), nodes0),
                    {"alpha_ext": 1.0, "alpha_int": 0.3})


def _ring_radius(svm, angle: np.ndarray) -> np.ndarray:
    """Radius of F = 0 along each direction (bisection; F < 0 inside, > 0 outside)."""
    lo, hi = np.full(len(angle), 0.6), np.full(len(angle), 1.4)
    direction = np.column_stack([np.cos(angle), np.sin(angle)])
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        outside = svm.decision_function(mid[:, None] * direction) > 0
        hi, lo = np.where(outside, mid, hi), np.where(outside, lo, mid)
    return 0.5 * (lo + hi)


# -- ellipsoid


def _ellipsoid_learned(schema, rng, prefix, *, min_points: int | None = None) -> list[Instance]:
    regions = schema.reachable
    if regions is None:
        return []
    out = []
    for k, db in enumerate(regions.databases):
        points = np.asarray(db.points, float)
        dim = points.shape[1]
        needed = dim + 2 if min_points is None else int(min_points)
        if len(points) < needed or np.linalg.matrix_rank(points - points.mean(axis=0)) < dim:
            continue
        out.append(Instance("ellipsoid", f"{prefix}D{k} τ={list(db.sequence)} group {db.group}",
                            len(points), (points,)))
    return out


def _ellipsoid_synthetic(size, rng) -> Instance:
    if size < 3:
        raise InvalidInputError(f"a 2-D ellipse needs at least 3 points, got size {size}")
    angle = 0.5
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    points = (rng.standard_normal((size, 2)) * [2.0, 0.5]) @ rotation.T + [1.0, -0.5]
    return Instance("ellipsoid", f"gaussian n={size}", size, (points,))


# -- keep_step


def _keep_step_learned(schema, rng, prefix, *, per_boundary: int = 4, eps_b: float = 0.1,
                       max_step: float | None = None,
                       spread: float = np.radians(60)) -> list[Instance]:
    log = schema.log
    moving = ~np.asarray(log.starts)[1:]
    out = []
    for b in schema.boundaries:
        dk = len(b.cause_idx)
        x = np.asarray(b.before, float)
        values = b.value(x)
        candidates = np.flatnonzero(values > 0)
        if len(candidates) == 0:
            continue
        chosen = rng.choice(candidates, size=min(per_boundary, len(candidates)), replace=False)
        bound = max_step
        if bound is None:
            motion = np.abs(np.diff(np.asarray(log.y)[:, list(b.cause_idx)], axis=0))[moving]
            bound = float(np.quantile(motion, 0.95))
        for c in np.sort(chosen):
            grad = b.gradient(x[c])[:dk]
            desired = _turned(-grad / np.linalg.norm(grad), spread, rng)
            desired *= bound * math.sqrt(dk) * rng.uniform(0.5, 1.0)
            rows = BoundaryRows(np.array([values[c]]), grad[None, :], eps_b)
            out.append(Instance("keep_step", f"{prefix}F_{b.source}{b.target} sample {c}", 1,
                                (desired, rows), {"max_step": bound}))
    return out


def _turned(direction: np.ndarray, spread: float, rng) -> np.ndarray:
    """``direction`` turned by a uniform angle in ±spread (2-D), jittered (3-D and more),
    or kept (1-D, where turning would flip it)."""
    if len(direction) == 1:
        return direction
    if len(direction) == 2:
        a = rng.uniform(-spread, spread)
        c, s = np.cos(a), np.sin(a)
        return np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]])
    jittered = direction + math.tan(spread) * rng.standard_normal(len(direction)) / math.sqrt(
        len(direction))
    return jittered / np.linalg.norm(jittered)


def _keep_step_synthetic(size, rng, *, n_vars: int = 2, max_step: float = 0.05) -> Instance:
    normals = rng.standard_normal((size, n_vars))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    slope = rng.uniform(50.0, 250.0, size)
    # each linearised boundary 0.2–1.5 step bounds from Δ = 0, which keeps it by ε = 0.1
    distance = rng.uniform(0.2, 1.5, size) * max_step
    rows = BoundaryRows(0.1 + slope * distance, normals * slope[:, None], 0.1)
    desired = rng.standard_normal(n_vars)
    desired *= 2.0 * max_step / np.linalg.norm(desired)
    return Instance("keep_step", f"random r={size} n={n_vars}", size, (desired, rows),
                    {"max_step": max_step})


# --------------------------------------------------------------------------- pictures


def _grid(points: np.ndarray, n: int = 120, pad: float = 0.15):
    lo, hi = points.min(axis=0), points.max(axis=0)
    margin = pad * np.max(hi - lo) + 1e-3  # the same on both axes: pictures are to scale
    return np.meshgrid(np.linspace(lo[0] - margin, hi[0] + margin, n),
                       np.linspace(lo[1] - margin, hi[1] + margin, n))


def _plot_svm(inst: Instance, solutions, colours, ax) -> None:
    X, labels = inst.args
    extra = X.shape[1] - 2
    near = np.ones(len(X), dtype=bool)
    if extra:
        near = np.linalg.norm(X[:, 2:] - inst.view, axis=1) <= inst.options["sigma"] / 4
    for mask, marker, colour, text in ((labels > 0, "o", "tab:blue", "before contact (+1)"),
                                       (labels < 0, "x", "tab:red", "after contact (−1)")):
        ax.plot(X[mask & near, 0], X[mask & near, 1], marker, mfc="none", color=colour, ms=4,
                label=text)
        ax.plot(X[mask & ~near, 0], X[mask & ~near, 1], marker, mfc="none", color="0.8", ms=3)
    gx, gy = _grid(X[:, :2])
    grid = np.column_stack([gx.ravel(), gy.ravel()]
                           + ([np.tile(inst.view, (gx.size, 1))] if extra else []))
    for k, (solver, svm) in enumerate(solutions.items()):
        F = svm.decision_function(grid).reshape(gx.shape)
        ax.contour(gx, gy, F, levels=[0.0], colors=[colours[solver]],
                   linewidths=2.5 - 0.4 * k, linestyles="-" if k % 2 == 0 else "--")
        ax.plot([], [], color=colours[solver], label=f"F = 0, {solver} ({svm.formulation_})")
    ax.set_xlabel("x[0]")
    ax.set_ylabel("x[1]")
    if extra:
        ax.set_xlabel(f"x[0]   (x[2:] = {_level_name(inst.view)}; grey: samples elsewhere)",
                      fontsize=8)
    ax.set_aspect("equal")


def _plot_contour(inst: Instance, solutions, colours, ax) -> None:
    svm, fixed, nodes0 = inst.args
    pts = np.vstack([nodes0] + [c.nodes for c in solutions.values()])
    gx, gy = _grid(pts, pad=0.3)
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.tile(fixed, (gx.size, 1))])
    ax.contour(gx, gy, svm.decision_function(grid).reshape(gx.shape), levels=[0.0],
               colors="k", linewidths=0.8)
    ax.plot([], [], "k-", lw=0.8, label="F = 0")
    ax.plot(nodes0[:, 0], nodes0[:, 1], "s", color="0.5", mfc="none", ms=6, label="start nodes")
    for k, (solver, curve) in enumerate(solutions.items()):
        z = curve.z(np.linspace(0.0, curve.s_max, 200))
        ax.plot(z[:, 0], z[:, 1], "-" if k % 2 == 0 else "--", color=colours[solver],
                lw=2.5 - 0.4 * k, label=f"z(s), {solver}")
        ax.plot(curve.nodes[:, 0], curve.nodes[:, 1], "o", color=colours[solver], ms=3)
    ax.set_aspect("equal")


def _plot_ellipsoid(inst: Instance, solutions, colours, ax) -> None:
    (points,) = inst.args
    if points.shape[1] != 2:
        raise InvalidInputError(f"plot_solutions draws 2-D ellipses; this instance is "
                                f"{points.shape[1]}-D")
    ax.plot(points[:, 0], points[:, 1], ".", color="0.3", ms=3, label="samples")
    t = np.linspace(0, 2 * np.pi, 200)
    for k, (solver, ell) in enumerate(solutions.items()):
        w, V = np.linalg.eigh(ell.shape)
        outline = ell.center + (np.column_stack([np.cos(t), np.sin(t)]) / np.sqrt(w)) @ V.T
        ax.plot(outline[:, 0], outline[:, 1], "-" if k % 2 == 0 else "--",
                color=colours[solver], lw=2.5 - 0.4 * k, label=solver)
    ax.set_aspect("equal")


def _plot_keep_step(inst: Instance, solutions, colours, ax) -> None:
    desired, rows = inst.args
    if rows.n_vars != 2:
        raise InvalidInputError(f"plot_solutions draws 2-D steps; this instance has "
                                f"{rows.n_vars} step variables")
    u = float(np.max(inst.options["max_step"]))
    span = 1.3 * max(u, float(np.max(np.abs(desired))))
    gx, gy = np.meshgrid(np.linspace(-span, span, 200), np.linspace(-span, span, 200))
    slack = rows.slack(np.column_stack([gx.ravel(), gy.ravel()])).T.reshape(-1, *gx.shape)
    ax.contourf(gx, gy, (slack.min(axis=0) < 0).astype(float), levels=[0.5, 1.5],
                colors=["0.85"])
    for s in slack:
        ax.contour(gx, gy, s, levels=[0.0], colors="0.4", linewidths=0.8)
    ax.plot([-u, u, u, -u, -u], [-u, -u, u, u, -u], ":", color="k", lw=1, label="step bounds")
    ax.annotate("", desired, (0, 0), arrowprops={"arrowstyle": "->", "color": "k", "lw": 1.5})
    ax.plot(*desired, "k*", ms=9, label="desired d")
    for k, (solver, step) in enumerate(solutions.items()):
        ax.plot(*step.delta, "o" if k % 2 == 0 else "x", color=colours[solver],
                ms=10 - 1.5 * k, mfc="none" if k % 2 == 0 else None, mew=2, label=f"Δ, {solver}")
    ax.set_xlim(-span, span)
    ax.set_ylim(-span, span)
    ax.set_xlabel("Δ[0]   (grey: violates a linearised row)", fontsize=8)
    ax.set_ylabel("Δ[1]")
    ax.set_aspect("equal")


# --------------------------------------------------------------------------- per problem


def _semi_axes(ell) -> np.ndarray:
    w, V = np.linalg.eigh(ell.shape)
    return (V / np.sqrt(w)) @ V.T  # M^(-1/2): lengths, unique (unlike λ, ψ)


@dataclass(frozen=True)
class _Spec:
    solve: Callable
    info: Callable[[Any], SolveInfo]
    solution: Callable[[Any, Instance], np.ndarray]
    learned: Callable
    synthetic: Callable
    plot: Callable
    size_label: str
    # (solver, instance, solver options) -> the formulation solved ("" if only one)
    formulation: Callable[[str, Instance, Mapping], str] = lambda solver, inst, options: ""
    # (solver, instance, solver options) -> whether the solver solves that formulation
    solves: Callable[[str, Instance, Mapping], bool] = lambda solver, inst, options: True


def _spec(problem: str) -> _Spec:
    if problem not in PROBLEMS:
        raise UnknownNameError("optimisation problem", problem, PROBLEMS)
    return _SPECS[problem]


_SPECS = {
    "svm": _Spec(fit_svm, lambda r: r.info_,
                 lambda r, inst: r.decision_function(inst.args[0]),
                 _svm_learned, _svm_synthetic, _plot_svm, "samples m",
                 _svm_formulation_of,
                 lambda solver, inst, options: (_svm_formulation_of(solver, inst, options)
                                                in formulations(solver))),
    "contour": _Spec(fit_contour, lambda r: r.info, lambda r, inst: r.nodes.ravel(),
                     _contour_learned, _contour_synthetic, _plot_contour, "nodes L"),
    "ellipsoid": _Spec(min_volume_ellipsoid, lambda r: r.info,
                       lambda r, inst: np.concatenate([r.center, _semi_axes(r).ravel()]),
                       _ellipsoid_learned, _ellipsoid_synthetic, _plot_ellipsoid, "points n"),
    "keep_step": _Spec(keep_step, lambda r: r.info, lambda r, inst: r.delta,
                       _keep_step_learned, _keep_step_synthetic, _plot_keep_step,
                       "boundary rows r"),
}
