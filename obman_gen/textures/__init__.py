"""Textures: hand skin (procedural subjects or a user folder), skin-tone matching, objects, clothing.

* :mod:`.skin` — :func:`skin_texture` paints a :class:`SkinSubject` in the
  hand's UV layout; :func:`subjects_library` / :func:`split_subjects` make and
  split (14/3/3 of 20, as ObMan) a library of synthetic subjects spanning
  Fitzpatrick I-VI (:mod:`.subjects`).
* :mod:`.folder` — :class:`TextureFolder`: user hand textures, split by subject folder.
* :mod:`.tone_match` — :func:`match_hand_texture`: ObMan's face-colour matching in HSV.
* :mod:`.object_textures` — :func:`object_texture` / :func:`object_texture_for_mesh`:
  procedural materials per category and part, in the object's UVs.
* :mod:`.clothing` — :func:`body_texture`: fabrics for the body.
* Building blocks: :mod:`.uvraster` (UV rasterisation, edge padding),
  :mod:`.hand_atlas` (per-texel 3-D points of the hand), :mod:`.noise`,
  :mod:`.color`, :mod:`.materials`, :mod:`.labels`, :mod:`.palettes`.

Textures are (H,W,3) uint8 sRGB with image row 0 at v = 1 (see :mod:`.uvraster`).
"""
from .clothing import FABRICS, body_texture
from .folder import TextureError, TextureFolder, read_rgb
from .hand_atlas import hand_texels, skin_mask
from .object_textures import object_texture, object_texture_for_mesh
from .skin import skin_texture
from .subjects import SkinSubject, split_subjects, subjects_library
from .tone_match import closest_textures, match_hand_texture, mean_skin_color, shift_hsv
from .uvraster import fill_background, rasterize_uv, sample_texture

__all__ = [
    "FABRICS", "SkinSubject", "TextureError", "TextureFolder", "body_texture", "closest_textures",
    "fill_background", "hand_texels", "match_hand_texture", "mean_skin_color", "object_texture",
    "object_texture_for_mesh", "rasterize_uv", "read_rgb", "sample_texture", "shift_hsv", "skin_mask",
    "skin_texture", "split_subjects", "subjects_library",
]
