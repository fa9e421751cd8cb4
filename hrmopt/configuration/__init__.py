"""Collision-free configuration planning: the paper's Eq. 12 (and Eq. 13) as one CasADi NLP.

Modules: :mod:`.options` (what is fixed when the NLP is built), :mod:`.blocks` (named
constraint blocks), :mod:`.nlp` (variables, parameters, blocks, checked points),
:mod:`.guess` (initial guesses), :mod:`.sqp` (the dense SQP, the default solver) and
:mod:`.sqp_native` (its iteration in C), :mod:`.report` (the checks of a solution),
:mod:`.planner` (solve and check), :mod:`.result`.

Decision variables ``x = [q, t, u, s]``:

* ``q = [rail, theta_1..theta_n]`` the configuration (the rail is free, so shallow
  targets need fewer inserted loop-bodies);
* ``t_i >= |theta_i|`` and ``u_i >= |theta_i - theta_prev_i|``: slacks that make the
  paper's non-smooth objective ``sum |theta_i| (+ sum |theta_i - theta_prev_i|)``
  smooth -- only with ``objective="paper"``;
* ``s_k``: one centerline arc length per checked point, so that the paper's
  ``D_pipe = min_s ||p - c(s)||`` (Eq. 11) becomes the smooth exact constraint
  ``||p_k(q) - c(s_k)||^2 <= rho_k^2``.

Checked points:

* the end of every link (D-H frames 1..n, the tip included), with
  ``rho = R - D_safe`` (Eq. 12, ``constraint="joints"``);
* with ``constraint="links"`` (default) also ``k`` interior points per link with
  ``rho = R - link_radius - sag - wall_tolerance - min_clearance``. ``sag`` bounds how
  far the segment between two admissible points can dip out of the admissible
  tube in a bend (a chord of length h across a circle of radius
  ``a = R_bend - rho`` dips by ``a - sqrt(a^2 - h^2/4)``), so every capsule keeps
  Coal clearance >= ``min_clearance_m``.

The target (and the previous configuration of Eq. 13, the camera axis, the
objective weights) are NLP parameters, the joint-change and rail limits are
bounds: the NLP is built once per robot, pipe and options and reused.

Plain Eq. 12 solves run a dense SQP (:mod:`.sqp`, compiled to C after a few solves) on
the NLP, and Ipopt solves it when the SQP does not converge or its solution fails the
checks (``solver="ipopt"``: Ipopt only; Eq. 13 solves always use Ipopt).
"""

from .nlp import ConfigurationNLP
from .options import TIP_TOLERANCE_M, TUBE_TOLERANCE_M, PlannerOptions
from .planner import ConfigurationPlanner, cached_planner, plan_configuration
from .result import ConfigurationResult

__all__ = [
    "TIP_TOLERANCE_M",
    "TUBE_TOLERANCE_M",
    "ConfigurationNLP",
    "ConfigurationPlanner",
    "ConfigurationResult",
    "PlannerOptions",
    "cached_planner",
    "plan_configuration",
]
