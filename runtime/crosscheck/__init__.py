"""Independent multibody codes built from the same configuration (Pinocchio, MuJoCo)."""

from runtime.crosscheck.pinocchio_tree import pinocchio_tree

__all__ = ["pinocchio_tree"]
