"""Independent references and cross-checks of the model, and the benchmarks.

Numpy Newton-Euler with the friction loop iterated to convergence (newton_euler), hinge torques
from the paper's formulas (hinge_torques), Pinocchio and MuJoCo trees of the same configuration
(pinocchio_tree, mujoco_tree; from the test extra), SymPy's own KanesMethod and Lagrange
derivations (kanes_method, lagrange, mechanics_chain), ``solardeploy validate`` (validate) and
``solardeploy bench`` (bench). Production code never imports this package.
"""
