"""Benchmark the Blender/Cycles engine: seconds per sample (3 views) at 256x256, default quality.

    .venv/bin/python bench/bench_render_engine.py [--frames 10] [--samples 8] [--no-denoise]
        [--synthetic] [--threads 0] [--device CPU] [--leak 0]

Scene: a hand-sized mesh of ~1.5K faces (the embedded MANO-format hand, or an ellipsoid with
--synthetic / when the hand cannot be built) and a ~3K-face textured object, random SH lighting,
a background image; every frame moves the vertices (the foreach_set path), changes the
lighting, the object texture and the seed, as a dataset run does. Prints wall and CPU seconds
per frame, the share of wall time inside bpy.ops.render.render, and per-view times.
``--leak N`` then renders N more frames with new object topology, material names and
textures every frame and prints the resident memory every N/10 frames.
"""
from __future__ import annotations

import argparse
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from obman_gen.scene import Camera, LightingSpec, MaterialSpec, MeshSpec, SceneDescription  # noqa: E402


def ellipsoid(radii, centre, n_u, n_v):
    th = np.linspace(0, np.pi, n_v + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, n_u, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    v = np.vstack([[0, 0, 1], ring, [0, 0, -1]])
    last, f = len(v) - 1, []
    for j in range(n_u):
        j2 = (j + 1) % n_u
        f += [[0, 1 + j, 1 + j2], [last, 1 + (n_v - 2) * n_u + j2, 1 + (n_v - 2) * n_u + j]]
    for i in range(n_v - 2):
        for j in range(n_u):
            j2 = (j + 1) % n_u
            a, b, c, d = 1 + i * n_u + j, 1 + i * n_u + j2, 1 + (i + 1) * n_u + j, 1 + (i + 1) * n_u + j2
            f += [[a, c, d], [a, d, b]]
    uv = np.c_[np.arctan2(v[:, 1], v[:, 0]) / (2 * np.pi) + 0.5, v[:, 2] * 0.5 + 0.5]
    return v * radii + centre, np.array(f), uv


def hand_mesh(synthetic: bool):
    """(verts, faces, face_material 0 palm / 1 fingers, uv, face_uv, description)."""
    if not synthetic:
        try:
            from obman_gen.hand import load_hand_model
            from scipy.spatial.transform import Rotation

            hand = load_hand_model("right")
            out = hand.forward(pose=np.zeros((1, 48)))
            rot = Rotation.from_euler("xyz", [-60, 20, 10], degrees=True).as_matrix()
            v = (out.verts[0] - out.joints[0, 4]) @ rot.T + [0, 0, -0.55]
            fm = (hand.part_labels[hand.faces].max(1) > 0).astype(int)
            return v, hand.faces, fm, hand.vt, hand.ft, f"embedded hand ({len(hand.faces)} faces)"
        except Exception as exc:  # the hand builder is optional for this benchmark
            print(f"(embedded hand unavailable: {exc}; using an ellipsoid)")
    v, f, uv = ellipsoid([0.04, 0.09, 0.02], [0.0, 0.02, -0.6], 40, 20)
    fm = (v[f].mean(1)[:, 1] > 0.05).astype(int)
    return v, f, fm, uv, f, f"ellipsoid ({len(f)} faces)"


def object_mesh(rng, n_u=56, n_v=28):
    v, f, uv = ellipsoid([0.035, 0.035, 0.08], [0.03, -0.02, -0.6], n_u, n_v)
    return v, f, uv


def random_sh(rng):
    sh = np.zeros(9)
    sh[0] = 0.5 + 0.9 * rng.random()
    sh[1:] = -0.7 * rng.random(8)
    return sh


SSS = 0.2


def make_scene(k, rng, hand, obj, tex_name="object", obj_name="object"):
    hv, hf, hfm, huv, hft, _ = hand
    ov, of, ouv = obj
    tex = rng.integers(0, 256, (256, 256, 3), dtype=np.uint8)
    skin = [MaterialSpec("skin_palm", (0.8, 0.55, 0.45), label=22, subsurface=SSS),
            MaterialSpec("skin_fingers", (0.8, 0.55, 0.45), label=24, subsurface=SSS)]
    jitter = 0.002 * np.sin(k + np.arange(len(hv)))[:, None]
    return SceneDescription(
        meshes=[MeshSpec("hand", "hand", hv + jitter, hf, skin, face_material=hfm, uv=huv, face_uv=hft),
                MeshSpec(obj_name, "object", ov, of, [MaterialSpec(tex_name, texture=tex, label=100)], uv=ouv, face_uv=of)],
        camera=Camera(),
        lighting=LightingSpec(sh_coeffs=random_sh(rng)),
        background=rng.integers(0, 256, (256, 256, 3), dtype=np.uint8),
        seed=k,
    )


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--no-denoise", action="store_true")
    ap.add_argument("--synthetic", action="store_true", help="an ellipsoid instead of the embedded hand")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--device", default="CPU")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene.cycles setting to try, e.g. --set denoising_quality=FAST (repeatable)")
    ap.add_argument("--leak", type=int, default=0, help="extra frames with changing topology/materials; prints RSS")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(0)
    hand = hand_mesh(args.synthetic)
    obj = object_mesh(rng)
    print(f"scene: hand = {hand[-1]}, object = ellipsoid ({len(obj[1])} faces), "
          f"{args.size}x{args.size}, {args.samples} samples, denoise={'off' if args.no_denoise else 'OIDN fast'}, "
          f"device={args.device}, threads={args.threads or 'auto'}, cpus={os.cpu_count()}")

    t_import = time.perf_counter()
    from render.scheduler import import_bpy

    import_bpy(args.threads)  # as the renderer does: Blender's scheduler sized for --threads, no spare thread spinning
    from render.engine import BlenderEngine
    t_import = time.perf_counter() - t_import

    eng = BlenderEngine(width=args.size, height=args.size, samples=args.samples, denoise=not args.no_denoise,
                        device=args.device, threads=args.threads)
    for kv in args.set:
        key, value = kv.split("=", 1)
        old = getattr(eng.scene.cycles, key)
        setattr(eng.scene.cycles, key, type(old)(value) if not isinstance(old, bool) else value.lower() == "true")
        print(f"scene.cycles.{key} = {getattr(eng.scene.cycles, key)!r} (default {old!r})")
    cam = Camera(args.size, args.size, 480.0 * args.size / 256, args.size / 2, args.size / 2)

    def scene_for(k, **kw):
        sc = make_scene(k, rng, hand, obj, **kw)
        sc.camera = cam
        sc.background = None if args.size != 256 else sc.background
        return sc

    t0 = time.perf_counter()
    eng.render(scene_for(-1))
    first = time.perf_counter() - t0
    print(f"import bpy+engine {t_import:.2f} s; first sample (kernel load, 3 views) {first:.2f} s")

    walls, cpus, inside, per_view = [], [], [], {v: [] for v in ("HO", "H", "O")}
    for k in range(args.frames):
        sc = scene_for(k)
        c0, w0 = time.process_time(), time.perf_counter()
        out = eng.render(sc)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        inside.append(sum(v.render_seconds for v in out.values()))
        for v, r in out.items():
            per_view[v].append(r.render_seconds)
    walls, cpus, inside = map(np.array, (walls, cpus, inside))
    print(f"s/frame (3 views): wall {walls.mean():.3f} (median {np.median(walls):.3f}, min {walls.min():.3f}), "
          f"CPU {cpus.mean():.3f} CPU-s")
    print(f"inside bpy.ops.render.render: {inside.mean():.3f} s = {100 * inside.sum() / walls.sum():.1f}% of wall; "
          f"outside (sync, EXR read, compositing): {(walls - inside).mean() * 1000:.1f} ms/frame")
    print("per view wall s: " + ", ".join(f"{v} {np.mean(t):.3f}" for v, t in per_view.items()))
    labels = set(np.unique(out["HO"].labels).tolist())
    print(f"labels in HO: {sorted(labels)}; hand pixels {int(np.isin(out['HO'].labels, (22, 24)).sum())}; "
          f"RSS {rss_mb():.0f} MB")

    if args.leak:
        step = max(1, args.leak // 10)
        print(f"memory over {args.leak} frames with new topology, material names and textures every frame:")
        for k in range(args.leak):
            n = 20 + (k % 7) * 4
            o = object_mesh(rng, n, n // 2)
            eng.render(_with_obj(scene_for(k, tex_name=f"tex{k}", obj_name=f"obj{k}"), o))
            if (k + 1) % step == 0:
                print(f"  frame {k + 1}: RSS {rss_mb():.0f} MB, bpy images {len(_bpy().data.images)}, "
                      f"materials {len(_bpy().data.materials)}, meshes {len(_bpy().data.meshes)}")
    eng.close()


def _with_obj(scene, obj):
    ov, of, ouv = obj
    m = scene.meshes[1]
    m.vertices, m.faces, m.uv, m.face_uv = ov, of, ouv, of
    return scene


def _bpy():
    import bpy

    return bpy


if __name__ == "__main__":
    main()
