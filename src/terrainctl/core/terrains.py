"""The 12 terrains of preset ``walas12`` (seed 000, Walas 2015): names and numbering only.

:data:`TERRAINS` lists them in the order and numbering of the paper's Fig. 2 (terrain
number = index + 1, the class numbers of its confusion matrices, Figs. 4 and 8-12);
:data:`ABBREV` gives the short names of its Figs. 14-20 captions, in the same order. The
per-modality parameter tables live in the modules of each sensor model
(:mod:`terrainctl.synthetic.walas12_tactile` for the foot F/T sensor).
"""

from __future__ import annotations

TERRAINS: tuple[str, ...] = (
    "artificial_grass",  # 1 (a)
    "grit",  # 2 (b)
    "pebbles",  # 3 (c)
    "sand",  # 4 (d)
    "green_rubber_tiles",  # 5 (e)
    "concrete_ground",  # 6 (f)
    "black_rubber_tiles",  # 7 (g)
    "wooden_boards",  # 8 (h)
    "rocks",  # 9 (i)
    "pvc_tiles",  # 10 (j)
    "ceramic_tiles",  # 11 (k)
    "carpet_tiles",  # 12 (l)
)

# Fig. 20 caption's abbreviations ("pcv" and "lin" as the paper spells them).
ABBREV: dict[str, str] = dict(
    zip(TERRAINS, ("ag", "grt", "peb", "snd", "gr", "cg", "br", "wd", "roc", "pcv", "cer", "lin"),
        strict=True)
)  # fmt: skip

__all__ = ["ABBREV", "TERRAINS"]
