"""General linear sensitivity analysis and error budgets (Abbott 1997, Chapter 2).

A *reference system* (the truth model, Eq. 2.1-2.3) and a *Kalman filter* (its own,
possibly wrong, model, Eq. 2.4-2.11) are stacked into the combined state
``x_c = [x_r; x_hat_f]`` (Eq. 2.15). Its mean-square matrix obeys

    P_c,k^+    = B_c,k P_c,k^- B_c,k^T + K_c,k R_r,k K_c,k^T          (Eq. 2.29, see below)
    P_c,k+1^-  = Phi_c,k P_c,k^+ Phi_c,k^T + Q_c,k                    (Eq. 2.27)
    P_e,k      = C_c,k P_c,k^+ C_c,k^T                                 (Eq. 2.30)

with ``Phi_c = [[Phi_r, 0], [B Gamma, Phi_f]]`` (Eq. 2.20), ``B_c = [[I, 0],
[K H_r, I - K H_f]]`` (Eq. 2.23), ``K_c = [0; K]`` (Eq. 2.24), ``C_c = [C_r, -C_f]``
(Eq. 2.26) and ``Q_c = blockdiag(Q_r, B Psi B^T)`` (Eq. 2.28). The recursion is linear
in ``Q_r``, ``R_r``, ``Psi`` and ``P_r(0)``, so every nonzero term of these matrices
is an *error source* whose contribution can be computed alone and the contributions
summed (Section 2.2). All sources share the filter's gains ``K_k`` (which depend only on
the filter's model), so here they are propagated together: a stack of combined
matrices, each source at its own states, propagated by one compiled loop over the steps
(:mod:`~lvnav_fusion.analysis.sensitivity.kernels`).

Linearized filter (Section 2.4). When the filter input depends on the nominal
trajectory (``Xi_k xbar_r,k != 0``, Eq. 2.50) or the measurement models disagree
about the nominal (``H_r xbar_r != H_f xbar_f``, Eq. 2.76 fails), Eq. 2.72-2.75 give
the true mean-square error. Those terms are deterministic: they drive the *mean*
``E[dx_c]`` (Eq. 2.74-2.75), which does not depend on any random source, and the
second moment of Eq. 2.72-2.73 is exactly ``covariance + mean mean^T``. The covariance
part still obeys Eq. 2.27/2.29 and still splits into per-source contributions; the
mean part is one more, deterministic, term (quadratic in the nominal, so it does not
scale with a source). :func:`run` returns both; :func:`extended_second_moment` is the
literal Eq. 2.72-2.75 recursion, kept to check that identity.

Thesis slips, and what this module does about them:

- Eq. 2.29 is printed with ``P_c,k`` on the right-hand side; the update acts on the
  predicted matrix ``P_c,k^-`` (compare Eq. 2.22, which maps ``x_c^-`` to ``x_c^+``).
  We use ``P_c,k^-``.
- Eq. 2.4 gives ``B_k`` the size ``n x j``; it multiplies ``u_k`` (``j x 1``) and adds
  to the filter state (``m x 1``), so it is ``m x j``. We require ``m x j``.

The filter's own covariance ``P_f`` is propagated alongside (Eq. 2.6, 2.10; the update
in Joseph form, equal to Eq. 2.7 for the filter's gain, and symmetric in floating point).
Initial combined matrix: ``P_c,0^- = blockdiag(P_r(0), 0)`` (the filter starts from
``x_hat_f(0) = 0``, as in Eq. 2.40-2.41).

Everything here is plain numpy and numba (no ROS); units are whatever the caller's matrices are in.
"""

from lvnav_fusion.analysis.sensitivity.filter_pass import _inv_small as _inv_small
from lvnav_fusion.analysis.sensitivity.filter_update import (
    _filter_gain as _filter_gain,
)
from lvnav_fusion.analysis.sensitivity.filter_update import (
    _substitution as _substitution,
)
from lvnav_fusion.analysis.sensitivity.filter_update import substituted
from lvnav_fusion.analysis.sensitivity.layout import _signed_factors as _signed_factors
from lvnav_fusion.analysis.sensitivity.naive import extended_second_moment, run_naive
from lvnav_fusion.analysis.sensitivity.problem import (
    KINDS,
    AnalysisSystem,
    BudgetResult,
    ErrorSource,
    SensitivityError,
    SensitivityProblem,
    Step,
    split_terms,
)
from lvnav_fusion.analysis.sensitivity.propagation import run

__all__ = [
    'KINDS',
    'AnalysisSystem',
    'BudgetResult',
    'ErrorSource',
    'SensitivityError',
    'SensitivityProblem',
    'Step',
    'extended_second_moment',
    'run',
    'run_naive',
    'split_terms',
    'substituted',
]
