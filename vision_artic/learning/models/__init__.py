"""Link models: how the pose of a child part depends on a latent action, given its parent.

``LINK_MODELS`` maps each family's ``type_name`` to its class: the one place the
learner, the model file, the exporter, the recording and the simulator find the
families (:mod:`vision_artic.core.families`). A new family is one new class in a module
of this package: a :class:`~vision_artic.core.link_model.LinkModel` subclass setting its
own ``type_name`` registers itself when defined, and every module here is imported with
the package. A class defined elsewhere joins
with :func:`register_link_model` (or by being defined, unless ``register=False``).
"""

from __future__ import annotations

import importlib
import pkgutil

from vision_artic.core.families import LINK_MODELS, register_family
from vision_artic.core.link_model import LinkModel


def register_link_model(cls: type[LinkModel]) -> type[LinkModel]:
    """Add a LinkModel class to :data:`LINK_MODELS` (usable as a class decorator)."""
    return register_family(cls)


for _info in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_info.name}")

from vision_artic.learning.models.lle_gp import LleGpLink  # noqa: E402
from vision_artic.learning.models.prismatic import PrismaticLink  # noqa: E402
from vision_artic.learning.models.rigid import RigidLink  # noqa: E402
from vision_artic.learning.models.rotational import RotationalLink  # noqa: E402

__all__ = ["LINK_MODELS", "LinkModel", "LleGpLink", "PrismaticLink", "RigidLink",
           "RotationalLink", "register_link_model"]
