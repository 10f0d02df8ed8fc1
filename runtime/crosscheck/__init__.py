"""Independent multibody codes built from the same configuration (Pinocchio, MuJoCo).

Import the submodules directly (``runtime.crosscheck.pinocchio_tree``,
``runtime.crosscheck.mujoco_tree``); each needs its package from the test extra.
"""
