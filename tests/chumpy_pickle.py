"""Fabricate model pickles the way the MANO / SMPL+H releases store them: chumpy objects
(pickled from stub classes registered under chumpy's module names), so the chumpy-free
loaders are tested on the real format without chumpy installed."""
from __future__ import annotations

import pickle
import sys
import types

import numpy as np


def pickle_with_chumpy(data: dict, as_ch: tuple[str, ...] = ("v_template",), select: str = "shapedirs",
                       drop: tuple[str, ...] = ()) -> bytes:
    """Pickle ``data`` (protocol 2) with ``select`` as a ``chumpy.reordering.Select`` over a
    permuted ``Ch`` and the ``as_ch`` keys as ``chumpy.ch.Ch``; ``drop`` keys are removed."""
    ch_mod = types.ModuleType("chumpy.ch")
    re_mod = types.ModuleType("chumpy.reordering")

    class Ch:  # state is the instance dict, as chumpy's __getstate__ returns
        pass

    class Select:
        pass

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    Select.__module__, Select.__qualname__ = "chumpy.reordering", "Select"
    ch_mod.Ch, re_mod.Select = Ch, Select
    names = ("chumpy", "chumpy.ch", "chumpy.reordering")
    saved = {k: sys.modules.get(k) for k in names}
    sys.modules.update({"chumpy": types.ModuleType("chumpy"), "chumpy.ch": ch_mod, "chumpy.reordering": re_mod})
    try:
        d = {k: v for k, v in data.items() if k not in drop}
        sd = np.asarray(d[select])
        perm = np.random.default_rng(1).permutation(sd.size)
        base = Ch()
        base.__dict__.update(x=np.empty(sd.size), _dirty_vars=set())
        base.x[perm] = sd.ravel()  # Select picks a.ravel()[idxs] back into order
        sel = Select()
        sel.__dict__.update(a=base, idxs=perm, preferred_shape=sd.shape)
        d[select] = sel
        for k in as_ch:
            c = Ch()
            c.__dict__.update(x=np.asarray(d[k]))
            d[k] = c
        return pickle.dumps(d, protocol=2)
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
