"""solardeploy: deployment dynamics of spacecraft solar arrays with stick-slip hinge friction.

Layers, each a subpackage, data flowing one way (``docs/model.md`` holds the physics):

- :mod:`solardeploy.modeling`: the validated configuration and the exact symbolic equations;
- :mod:`solardeploy.codegen`: CasADi functions, control laws, C, the manifest;
- :mod:`solardeploy.generated`: the committed generated models (files only);
- :mod:`solardeploy.runtime`: numbers only: find a model, integrate, scenarios, tuning;
- :mod:`solardeploy.validation`: independent references, cross-checks, benchmarks;
- :mod:`solardeploy.cli`: the ``solardeploy`` command, the only place that generates on demand.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("solardeploy")
except PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
    __version__ = "0+unknown"
