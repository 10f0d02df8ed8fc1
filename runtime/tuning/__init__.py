"""Gradient-based tuning of the attitude controller and the mechanism (``solardeploy tune``): the spec,
the closed-loop CasADi graph and its adjoint, the optimiser, the TOML output and the PD/fuzzy
comparison."""
