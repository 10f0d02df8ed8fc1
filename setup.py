"""Packaging: the checkout's top-level folders become subpackages of the one package ``solardeploy``.

The checkout root is the ``solardeploy`` package (its ``__init__.py``, ``__main__.py`` and
``cli.py``); ``modeling/`` installs as ``solardeploy.modeling`` and so on. Every subpackage of
the layers is found here, so a new folder with an ``__init__.py`` cannot be left out of the wheel.
Everything else (metadata, dependencies, package data) is in pyproject.toml.
"""

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

LAYERS = ("modeling", "codegen", "generated", "runtime", "validation", "benchmarks", "tests")


class BuildPyWithoutSetupScript(build_py):
    """The root package is the checkout root: leave this script out of it."""

    def find_package_modules(self, package, package_dir):
        modules = super().find_package_modules(package, package_dir)
        return [m for m in modules if not (package == "solardeploy" and m[1] == "setup")]


setup(
    package_dir={"solardeploy": "."},
    packages=["solardeploy"] + [f"solardeploy.{name}" for name in
                                find_packages(include=[f"{layer}{tail}" for layer in LAYERS
                                                       for tail in ("", ".*")])],
    cmdclass={"build_py": BuildPyWithoutSetupScript},
)
