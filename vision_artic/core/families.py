"""The registry of link-model families: ``type_name`` -> class.

Each :class:`~vision_artic.core.link_model.LinkModel` subclass that sets its own
``type_name`` joins :data:`LINK_MODELS` as it is defined. The built-in families live in
:mod:`vision_artic.learning.models`; :func:`families` loads them on first use, so readers
below the learning stage (the model file) find them without importing it by name.
"""

from __future__ import annotations

import importlib

from vision_artic.errors import VisionArticError, suggest

#: Package whose modules define the built-in families (loaded by :func:`families`).
BUILTIN_FAMILIES = "vision_artic.learning.models"

#: Every registered link-model family by its ``type_name``, ordered by ``rank``.
LINK_MODELS: dict[str, type] = {}


def register_family(cls: type) -> type:
    """Add (or replace) a family in :data:`LINK_MODELS`, kept sorted by ``rank`` (then
    by the order of registration)."""
    LINK_MODELS[cls.type_name] = cls
    ordered = sorted(LINK_MODELS.items(), key=lambda kv: kv[1].rank)
    LINK_MODELS.clear()
    LINK_MODELS.update(ordered)
    return cls


def families() -> dict[str, type]:
    """:data:`LINK_MODELS` with the built-in families loaded."""
    importlib.import_module(BUILTIN_FAMILIES)
    return LINK_MODELS


def family(type_name: str) -> type:
    """The registered family named ``type_name``; VisionArticError (with the closest
    name) if there is none."""
    known = families()
    if type_name not in known:
        close = suggest(str(type_name), list(known))
        hint = f"; did you mean {close!r}?" if close else ""
        raise VisionArticError(f"unknown link model type {type_name!r} (known: "
                               f"{', '.join(known)}){hint}")
    return known[type_name]
