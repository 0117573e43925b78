"""Contact localization: where on the robot body each collision happened."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.contact.evidence import EvidenceSettings
    from ftlog.contact.geometry import skeleton
    from ftlog.contact.localize import (
        ContactFrames,
        Localization,
        LocalizeSettings,
        assign_link,
        localize_many,
        nothing_beyond,
        shape_misfit,
    )
    from ftlog.contact.surface import Mesh, Surfaces, mesh_entry, normals

# localize, a function named as its module, is imported from it
__all__ = [
    "ContactFrames",
    "EvidenceSettings",
    "Localization",
    "LocalizeSettings",
    "Mesh",
    "Surfaces",
    "assign_link",
    "localize_many",
    "mesh_entry",
    "normals",
    "nothing_beyond",
    "shape_misfit",
    "skeleton",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "evidence": "EvidenceSettings",
        "geometry": "skeleton",
        "localize": (
            "ContactFrames Localization LocalizeSettings assign_link localize_many nothing_beyond "
            "shape_misfit"
        ),
        "surface": "Mesh Surfaces mesh_entry normals",
    },
)
