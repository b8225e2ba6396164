"""robustmbs: robust design of multibody systems under uncertainty.

Layers (each knows only the ones before it): :mod:`robustmbs.multibody` (the nominal
model, Eq. 1 of Batou & Soize's paper), :mod:`robustmbs.solvers`, :mod:`robustmbs.stochastic`
(probabilistic model and Monte Carlo), :mod:`robustmbs.comfort` (ISO 2631-1),
:mod:`robustmbs.design` (least-squares robust design), :mod:`robustmbs.models` (ready models),
:mod:`robustmbs.study` (studies, results, report) and the ``robustmbs`` command line.
"""

from importlib.metadata import PackageNotFoundError, version

from robustmbs.errors import InputError, ModelError, SimulationError

try:
    # pyproject.toml is the one place the version is written; the installed metadata carries it
    __version__ = version("robustmbs")
except PackageNotFoundError:  # a source tree on sys.path that was never installed
    __version__ = "0+unknown"

__all__ = ["InputError", "ModelError", "SimulationError", "__version__"]
