"""The ready models as model files (TOML, packaged next to their factories).

``quarter_car.toml`` and ``reference_vehicle.toml`` build the models of :func:`quarter_car`
and :func:`reference_vehicle`, with the factories' keyword arguments and defaults as their
``[parameters]`` (tested); they are the worked examples of the model-file format
(``docs/tutorials/model-files.md``) and a starting point for a user's own model.
"""

from __future__ import annotations

from importlib import resources
from importlib.resources.abc import Traversable

from robustmbs.errors import InputError

__all__ = ["MODEL_FILES", "model_file"]

#: The packaged model files, by name.
MODEL_FILES: tuple[str, ...] = ("quarter_car", "reference_vehicle")


def model_file(name: str) -> Traversable:
    """The packaged model file ``name`` (one of :data:`MODEL_FILES`), for :func:`~robustmbs.multibody.load_model`.

    Examples
    --------
    >>> model_file("quarter_car").name
    'quarter_car.toml'
    """
    if name not in MODEL_FILES:
        raise InputError(f"`name` must be one of the packaged model files {list(MODEL_FILES)}, got {name!r}")
    return resources.files("robustmbs.models").joinpath(f"{name}.toml")
