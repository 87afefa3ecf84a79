"""Object categories of ObMan: ShapeNetCore.v2 synsets and real-world sizes."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Category:
    name: str
    synset: str
    #: Range of the object's largest extent (bounding-box diagonal is not used) in metres,
    #: used to give unit-normalised ShapeNet meshes a real-world scale and to bound
    #: the procedural generators.
    size_range_m: tuple[float, float]


CATEGORIES: dict[str, Category] = {
    c.name: c
    for c in (
        Category("bottle", "02876657", (0.14, 0.30)),
        Category("bowl", "02880940", (0.10, 0.20)),
        Category("can", "02946921", (0.09, 0.16)),
        Category("jar", "03593526", (0.10, 0.22)),
        Category("knife", "03624134", (0.16, 0.30)),
        Category("cellphone", "02992529", (0.11, 0.17)),
        Category("camera", "02942699", (0.09, 0.14)),
        Category("remote_control", "04074963", (0.14, 0.22)),
        Category("mug", "03797390", (0.09, 0.14)),
    )
}
#: The 8 categories of the paper (mug is optional, as in ObMan's released split).
DEFAULT_CATEGORIES: tuple[str, ...] = (
    "bottle", "bowl", "can", "jar", "knife", "cellphone", "camera", "remote_control",
)
SYNSET_TO_CATEGORY = {c.synset: c.name for c in CATEGORIES.values()}


def dataset_class_id(record: dict) -> str:
    """The ``class_id`` a dataset files an object under (``objects/<class_id>/...`` and the meta key).

    ObMan's loaders expect a ShapeNet synset: the record's own, else the synset of the ObMan
    category of that name (a user's folder called ``bottle``); a free-form category of a mesh
    folder ("plush", "cans") has none and is filed under its own name.
    """
    if record.get("synset"):
        return str(record["synset"])
    cat = str(record.get("category") or "object")
    known = CATEGORIES.get(cat)
    return known.synset if known else cat
