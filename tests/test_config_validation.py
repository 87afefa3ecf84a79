"""Config values: every bad value is one ConfigError at load naming the key, the value and the
allowed range; valid overrides (lists, after the command) work; nothing is written on a bad value."""
from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from obman_gen.cli import main
from obman_gen.config import Config, ConfigError, load_config

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("override, allowed", [
    ("render.n_train=-5", ">= 0"),
    ("render.n_val=-1", ">= 0"),
    ("render.n_test=-2", ">= 0"),
    ("objects.per_category=-1", ">= 0"),
    ("objects.max_per_category=-3", ">= 0"),
    ("render.shard_size=0", ">= 1"),
    ("grasps.jobs=0", ">= 1"),
    ("grasps.n_chains=0", ">= 1"),
    ("grasps.n_steps=-4", ">= 1"),
    ("grasps.keep=0", ">= 1"),
    ("demo.jobs=0", ">= 1"),
    ("demo.render_samples=0", ">= 1"),
    ("render.cycles_samples=0", ">= 1"),
    ("render.jpeg_quality=0", "from 1 to 100"),
    ("render.jpeg_quality=101", "from 1 to 100"),
    ("render.threads=-1", ">= 0"),
    ("render.width=0", ">= 1"),
    ("render.height=-3", ">= 1"),
    ("render.texture_size=0", ">= 1"),
    ("render.max_attempts=0", ">= 1"),
    ("render.min_obj_visibility=1.5", "from 0 to 1"),
    ("render.min_obj_visibility=-0.1", "from 0 to 1"),
    ("render.z_min=-0.5", "> 0"),
])
def test_out_of_range_value_names_key_value_and_range(override, allowed):
    key, value = override.split("=")
    with pytest.raises(ConfigError) as exc:
        load_config(None, [override])
    msg = str(exc.value)
    assert "\n" not in msg
    assert key in msg and f"got {value}" in msg and allowed in msg, msg


def test_z_min_above_z_max_names_both_keys(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[render]\nz_min = 0.9\nz_max = 0.6\n")
    with pytest.raises(ConfigError, match=r"c\.toml: render\.z_min \(0\.9\) must be <= render\.z_max \(0\.6\)"):
        load_config(p)
    # Overrides are validated together: a later one may fix what an earlier one leaves inconsistent.
    cfg = load_config(None, ["render.z_min=0.9", "render.z_max=1.0"])
    assert (cfg.render.z_min, cfg.render.z_max) == (0.9, 1.0)


@pytest.mark.parametrize("toml, key", [
    ('[paths]\nout_dir = 5\n', "paths.out_dir"),
    ('[objects]\nsplit_fractions = "abc"\n', "objects.split_fractions"),
    ('[objects]\nsplit_fractions = [0.7, "x", 0.15]\n', "objects.split_fractions[1]"),
    ('[render]\nn_train = 2.5\n', "render.n_train"),
    ('render = 3\n', "'render' is a section"),
    ('[render]\ncolour = "red"\n', "unknown config key 'render.colour'"),
])
def test_wrong_types_and_unknown_keys_in_a_file(tmp_path, toml, key):
    p = tmp_path / "bad.toml"
    p.write_text(toml)
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: ") and key in msg and "\n" not in msg, msg


def test_list_overrides_parse():
    cfg = load_config(None, ["objects.split_fractions=0.6,0.2,0.2", "objects.categories=can,bowl"])
    assert cfg.objects.split_fractions == [0.6, 0.2, 0.2] and cfg.objects.categories == ["can", "bowl"]
    assert load_config(None, ["objects.split_fractions=[0.5, 0.25, 0.25]"]).objects.split_fractions == [0.5, 0.25, 0.25]
    # A string key keeps the text as typed, even when it reads as a number.
    assert load_config(None, ["paths.mano_dir=2024"]).paths.mano_dir == "2024"
    with pytest.raises(ConfigError, match=r"objects\.split_fractions must be 3 non-negative numbers"):
        load_config(None, ["objects.split_fractions=0.5,0.5,0.5"])


def test_set_works_before_and_after_the_command(capsys):
    assert main(["--set", "seed=4", "config", "--set", "render.n_train=7",
                 "--set", "objects.split_fractions=0.7,0.15,0.15"]) == 0
    printed = tomllib.loads(capsys.readouterr().out)
    assert printed["seed"] == 4 and printed["render"]["n_train"] == 7
    assert printed["objects"]["split_fractions"] == [0.7, 0.15, 0.15]


def test_config_command_prints_every_key_with_its_default(capsys):
    assert main(["config"]) == 0
    assert tomllib.loads(capsys.readouterr().out) == Config().to_dict()


def test_bad_value_is_one_line_exit_2(capsys):
    assert main(["config", "--set", "render.jpeg_quality=0"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("error: ") and "render.jpeg_quality" in err and "got 0" in err


def test_negative_count_does_not_overwrite_the_render_plan(tmp_path, capsys):
    man = tmp_path / "manifests"
    sets = ["--set", f"paths.manifests_dir={json.dumps(str(man))}", "--set", "render.n_train=4",
            "--set", "render.shard_size=2"]
    assert main(sets + ["render", "--plan"]) == 0
    plan = man / "render_plan.json"
    before = plan.read_bytes()
    capsys.readouterr()
    assert main(sets + ["render", "--plan", "--set", "render.n_train=-5"]) == 2
    err = capsys.readouterr().err
    assert "render.n_train" in err and "-5" in err
    assert plan.read_bytes() == before


def test_console_prints_one_line_without_traceback(tmp_path):
    res = subprocess.run([sys.executable, "-m", "obman_gen.cli", "--set", "render.threads=-1", "config"],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.strip().count("\n") == 0 and "Traceback" not in res.stderr
    assert res.stderr.startswith("error: --set render.threads=-1: render.threads must be an integer >= 0, got -1")
