"""The optimisation problems of planning-space shift, each with named solvers.

======================  =======================  ==========================================
function                paper                    solvers (default first)
======================  =======================  ==========================================
``fit_svm``             Eq. 3.9–3.12 (LSVM)      clarabel, cvxpy, casadi, lsvm, sklearn
                        or libsvm's C-SVC        (``formulation=``, ``formulations(solver)``)
``fit_contour``         Eq. 3.18–3.30            sqp, ipopt, gradient
``min_volume_ellipsoid``  Eq. 3.39–3.40          clarabel, cvxpy, todd-yildirim, nelder-mead
``keep_step``           Alg. 1, Eq. 3.44         clarabel, cvxpy, osqp, sampling
======================  =======================  ==========================================

``available_solvers(problem)`` lists the installed backends of ``"svm"``, ``"contour"``,
``"ellipsoid"`` or ``"keep_step"``. Every result carries a :class:`SolveInfo`; anything but
an accurate solution raises :class:`pss_opt.SolverError`.
"""

from ._base import SolveInfo, Status, available_solvers
from .contour import BoundaryCurve, fit_contour
from .ellipsoid import AffineForm, Ellipsoid, PaperParams, min_volume_ellipsoid
from .keep_step import BoundaryRows, Step, keep_step
from .svm import KernelSVM, fit_svm, formulations

__all__ = [
    "Status", "SolveInfo", "available_solvers",
    "fit_svm", "KernelSVM", "formulations",
    "fit_contour", "BoundaryCurve",
    "min_volume_ellipsoid", "Ellipsoid", "PaperParams", "AffineForm",
    "keep_step", "BoundaryRows", "Step",
]
