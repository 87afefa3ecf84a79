"""One typed configuration for every stage: a TOML file plus ``section.key=value`` overrides.

Every asset path is optional: empty means "use the embedded default". Relative
paths are relative to the working directory. Each output directory receives the
resolved configuration (``config.resolved.toml``) so a run can be reproduced.
"""
from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from obman_gen.objects.categories import CATEGORIES, DEFAULT_CATEGORIES


class ConfigError(ValueError):
    """A configuration file or override is invalid; the message names the key and the source."""


@dataclass
class PathsConfig:
    """Asset and output locations. Empty asset paths select the embedded defaults."""

    mano_dir: str = ""  # folder with MANO_RIGHT.pkl / MANO_LEFT.pkl (real MANO release)
    shapenet_root: str = ""  # ShapeNetCore.v2 root (<synset>/<model_id>/models/model_normalized.obj)
    smplh_dir: str = ""  # SMPL+H model files (smplh/SMPLH_{FEMALE,MALE,NEUTRAL}.pkl|npz); empty = embedded body
    mocap: str = ""  # AMASS-style .npz file or folder with SMPL+H poses; empty = sampled poses
    lsun_root: str = ""  # folder of LSUN LMDB databases, e.g. bedroom_train_lmdb/
    imagenet_root: str = ""  # ImageNet-style folder tree of JPEGs
    backgrounds_dir: str = ""  # any folder of background images
    hand_textures_dir: str = ""
    body_textures_dir: str = ""
    assets_dir: str = "data/assets"  # generated assets: procedural meshes, hand files
    manifests_dir: str = "manifests"  # objects.jsonl, grasps/, shard plans
    out_dir: str = "data/obman"  # the rendered dataset
    cache_dir: str = ""  # embedded-hand cache (default: $OBMAN_GEN_CACHE or ~/.cache/obman-gen)


@dataclass
class HandConfig:
    side: str = "right"  # 'right' | 'left'


@dataclass
class ObjectsConfig:
    categories: list[str] = field(default_factory=lambda: list(DEFAULT_CATEGORIES))
    per_category: int = 25  # procedural instances per category
    include_mug: bool = False
    max_per_category: int = 0  # cap on ShapeNet models per category; 0 = all
    split_fractions: list[float] = field(default_factory=lambda: [0.7, 0.15, 0.15])  # train, val, test
    # user mesh folders, one [[objects.sources]] table each (keys: obman_gen/objects/sources.py)
    sources: list[dict] = field(default_factory=list)


@dataclass
class GraspsConfig:
    jobs: int = 1  # worker processes (one object per task)
    n_chains: int = 24  # annealing chains run in lock-step
    n_steps: int = 250  # annealing steps per chain
    mu: float = 0.5  # friction coefficient for the grasp wrench space
    keep: int = 2  # grasps kept per object (ObMan: 2)
    max_penetration_mm: float = 2.0
    simulate: bool = True  # pybullet displacement of kept grasps
    max_sim_displacement_mm: float = 30.0  # a simulated grasp that lets the object move farther is rejected; 0 = keep all
    max_object_width_mm: float = 0.0  # objects with a wider smallest extent are recorded too large; 0 = the hand's span, < 0 = no limit


RENDER_DEVICES = ("CPU", "CUDA", "OPTIX", "HIP", "ONEAPI", "METAL", "AUTO")


@dataclass
class RenderConfig:
    n_train: int = 200  # samples per split (ObMan: 141K / 6K / 6K)
    n_val: int = 20
    n_test: int = 20
    shard_size: int = 20  # samples per shard (one `make render SHARD=n` job)
    width: int = 256
    height: int = 256
    cycles_samples: int = 8
    denoise: bool = True  # OpenImageDenoise, fast prefilter
    device: str = "CPU"  # CPU | CUDA | OPTIX | HIP | ONEAPI | METAL | AUTO (the best GPU found, else CPU)
    threads: int = 0  # Cycles threads (0 = all cores)
    jpeg_quality: int = 95
    body: bool = True  # render the body holding the hand (False: hand + object alone)
    smplh_gender: str = "auto"  # SMPL+H file: auto (each gender found, drawn per sample) | female | male | neutral
    texture_size: int = 256  # skin and object textures (texels per side); a hand spans ~100 px
    z_min: float = 0.5  # hand-root depth range (m)
    z_max: float = 0.8
    min_hand_pixels: int = 100  # visibility filter (ObMan's thresholds)
    min_obj_pixels: int = 100
    min_obj_visibility: float = 0.4  # share of the object's O-pixels still visible in HO
    max_attempts: int = 50  # resampling attempts per sample index before the shard reports it
    recycle_every: int = 200  # a worker process renders this many samples, then is replaced (0 = never)


@dataclass
class DemoConfig:
    out_dir: str = "data/demo"
    per_category: int = 4  # objects built per category
    grasp_objects_per_category: int = 1  # objects planned per category
    render_samples: int = 32  # samples rendered (train split)
    jobs: int = 2


@dataclass
class Config:
    seed: int = 0  # the one base seed every random stream derives from
    paths: PathsConfig = field(default_factory=PathsConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)
    grasps: GraspsConfig = field(default_factory=GraspsConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    demo: DemoConfig = field(default_factory=DemoConfig)

    def validate(self) -> None:
        if self.hand.side not in ("right", "left"):
            raise ConfigError(f"hand.side must be 'right' or 'left', got {self.hand.side!r}")
        unknown = [c for c in self.objects.categories if c not in CATEGORIES]
        if unknown:
            raise ConfigError(f"objects.categories: unknown {unknown}; valid: {sorted(CATEGORIES)}")
        fr = self.objects.split_fractions
        if len(fr) != 3 or any(f < 0 for f in fr) or abs(sum(fr) - 1.0) > 1e-6:
            raise ConfigError(f"objects.split_fractions must be 3 non-negative numbers summing to 1, got {fr}")
        if self.render.device.upper() not in RENDER_DEVICES:
            raise ConfigError(f"render.device must be one of {', '.join(RENDER_DEVICES)}, got {self.render.device!r}")
        if self.render.smplh_gender not in ("auto", "female", "male", "neutral"):
            raise ConfigError(f"render.smplh_gender must be auto, female, male or neutral, "
                              f"got {self.render.smplh_gender!r}")
        if self.render.shard_size < 1:
            raise ConfigError("render.shard_size must be >= 1")
        if self.seed < 0:
            raise ConfigError(f"seed must be non-negative, got {self.seed}")
        from obman_gen.objects.sources import SourceError, parse_source

        for i, table in enumerate(self.objects.sources):
            try:
                parse_source(table, i)
            except SourceError as exc:
                raise ConfigError(str(exc)) from exc

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _apply(obj: Any, data: dict[str, Any], source: str, prefix: str = "") -> None:
    fields = {f.name: f for f in dataclasses.fields(obj)}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key not in fields:
            raise ConfigError(f"{source}: unknown config key {name!r}; known: {sorted(prefix + k for k in fields)}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: {name!r} is a section, got {value!r}")
            _apply(current, value, source, f"{name}.")
        else:
            setattr(obj, key, _coerce(current, value, name, source))


def _coerce(current: Any, value: Any, name: str, source: str) -> Any:
    if isinstance(current, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(current, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(current, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(current, str):
        return str(value)
    elif isinstance(current, list):
        if isinstance(value, list):
            return value
        if isinstance(value, str):
            return [v.strip() for v in value.split(",") if v.strip()]
    raise ConfigError(f"{source}: {name!r} expects {type(current).__name__}, got {value!r}")


def parse_override(text: str) -> dict[str, Any]:
    """``'objects.per_category=5'`` -> ``{'objects': {'per_category': 5}}`` (TOML value syntax,
    bare words taken as strings)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected section.key=value")
    key, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    out: dict[str, Any] = {}
    node = out
    parts = key.strip().split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def load_config(path: str | os.PathLike | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Defaults, then the TOML file (if any), then overrides, then validation."""
    cfg = Config()
    if path:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"{p}: config file not found")
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: invalid TOML ({exc})") from exc
        _apply(cfg, data, str(p))
    for ov in overrides:
        _apply(cfg, parse_override(ov), f"override {ov!r}")
    cfg.validate()
    return cfg


def config_toml(cfg: Config) -> str:
    return tomli_w.dumps(cfg.to_dict())


def write_resolved_config(cfg: Config, out_dir: str | os.PathLike, name: str = "config.resolved.toml") -> Path:
    """Write the resolved configuration next to a stage's outputs."""
    from obman_gen import __version__
    from obman_gen.atomic import write_text

    path = Path(out_dir) / name
    write_text(path, f"# obman-gen {__version__}: resolved configuration of this output\n" + config_toml(cfg))
    return path
