"""The optimisation problems of planning-space shift, each with named solvers.

===================  ==========================  ==========================================
function             paper                       solvers (default first)
===================  ==========================  ==========================================
``fit_svm``          Eq. 3.9–3.12 (LSVM dual)    clarabel, cvxpy, casadi, lsvm, sklearn
``fit_contour``      Eq. 3.18–3.30               sqp, ipopt, gradient
``min_volume_ellipsoid``  Eq. 3.39–3.40          clarabel, cvxpy, todd-yildirim, nelder-mead
``keep_step``        Alg. 1, Eq. 3.44            clarabel, cvxpy, osqp, sampling
===================  ==========================  ==========================================
"""

from ._base import SolveInfo, Status, available_solvers

__all__ = ["Status", "SolveInfo", "available_solvers"]
