"""The experiment file's ``[scene]``: what surrounds the cube (:mod:`vsvision.plant.scene`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config import Strict, Vec3


class SceneSection(Strict):
    """What surrounds the cube (see :mod:`vsvision.plant.scene`): ``backdrop`` (``none``: the
    paper's black world; ``lab``, ``windows``, ``posters``: a textured room of half-side
    ``room_half_m``, m), ``distractors`` (LED-like spots on the walls), ``near_distractors``
    (spots on the cube's front and back sides, 1.5 LED radii from LEDs edge to edge),
    ``second_target_offset_m`` (a second
    cube, its centre in the cube frame, m), ``shading`` (lit sides, specular), ``vignetting``
    (fractional loss at the corners), ``seed`` (textures and positions)."""

    backdrop: Literal["none", "lab", "windows", "posters"] = "none"
    room_half_m: float = Field(default=1.6, ge=0.8, le=20.0)
    distractors: int = Field(default=0, ge=0, le=500)
    near_distractors: int = Field(default=0, ge=0, le=32)
    second_target_offset_m: Vec3 | None = None
    shading: bool = False
    vignetting: float = Field(default=0.0, ge=0.0, le=0.9)
    seed: int = Field(default=0, ge=0)

    @property
    def active(self) -> bool:
        """Whether anything is added to the black world."""
        return self != SceneSection()


__all__ = ["SceneSection"]
