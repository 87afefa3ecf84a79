from __future__ import annotations

import numpy as np
import pytest

from obman_gen.config import ConfigError, load_config, write_resolved_config
from obman_gen.seeding import derive_rng, derive_seed


def test_derived_streams_are_deterministic_and_distinct():
    """The same stream in another process with another string-hash salt (a stream keyed by Python's
    salted ``hash`` or by any process state would differ), and distinct streams for distinct keys."""
    import json
    import os
    import subprocess
    import sys

    a = derive_rng(7, "render", 12, 0).random(4)
    code = ("import json; from obman_gen.seeding import derive_rng, derive_seed; "
            "print(json.dumps([derive_rng(7, 'render', 12, 0).random(4).tolist(), derive_seed(7, 'x', 'a')]))")
    for salt in ("1", "2"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                             env={**os.environ, "PYTHONHASHSEED": salt}).stdout
        there, seed_there = json.loads(out.splitlines()[-1])
        np.testing.assert_array_equal(a, there)
        assert derive_seed(7, "x", "a") == seed_there
    others = [derive_rng(7, "render", 12, 1), derive_rng(7, "render", 13, 0), derive_rng(8, "render", 12, 0),
              derive_rng(7, "grasps", 12, 0), derive_rng(7, "render", "12", 0)]
    for g in others:
        assert not np.array_equal(a, g.random(4))
    assert derive_seed(7, "x", "a") != derive_seed(7, "x", "b")


def test_stage_and_item_do_not_alias():
    # ("ab", 1) and ("a", "b1")-style concatenation collisions must not happen.
    assert not np.array_equal(derive_rng(0, "ab", 1).random(3), derive_rng(0, "a", "b1").random(3))
    assert not np.array_equal(derive_rng(0, "s", 1, 2).random(3), derive_rng(0, "s", 2, 1).random(3))


def test_config_file_and_overrides(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('seed = 3\n[paths]\nmano_dir = "/x/mano"\n[objects]\nper_category = 2\n')
    cfg = load_config(p, ["objects.per_category=5", "objects.categories=bottle,can", "hand.side=left"])
    assert cfg.seed == 3 and cfg.paths.mano_dir == "/x/mano"
    assert cfg.objects.per_category == 5 and cfg.objects.categories == ["bottle", "can"]
    assert cfg.hand.side == "left"
    out = write_resolved_config(cfg, tmp_path / "out")
    again = load_config(out)
    assert again.to_dict() == cfg.to_dict()


@pytest.mark.parametrize("override, match", [
    ("objects.per_categroy=5", "per_categroy"),
    ("objects.per_category=abc", "per_category"),
    ("hand.side=middle", "hand.side"),
    ("objects.categories=bottle,spoon", "spoon"),
])
def test_bad_config_names_the_key(override, match):
    with pytest.raises(ConfigError, match=match):
        load_config(None, [override])


def test_unknown_key_in_file_names_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[render]\nsamples = 3\n")
    with pytest.raises(ConfigError, match="bad.toml"):
        load_config(p)
