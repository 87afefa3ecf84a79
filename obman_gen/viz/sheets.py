"""Contact sheets that let a person judge the assets at a glance."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from obman_gen.atomic import atomic_path  # noqa: E402
from obman_gen.hand.model import HandModel  # noqa: E402
from obman_gen.hand.postures import POSTURE_NAMES, posture_pose  # noqa: E402
from obman_gen.seeding import derive_rng  # noqa: E402
from obman_gen.viz.mesh_view import MeshLayer, draw_meshes, view_rotation  # noqa: E402

SKIN = (0.87, 0.68, 0.57)
# Dorsal view (looking down at the back of the hand: the camera on +y) and a thumb-side view.
HAND_VIEWS = {"dorsal": view_rotation(0, 90), "side": view_rotation(90, 10)}


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def hand_sheet(model: HandModel, out_path: str | os.PathLike, seed: int = 0, n_random: int = 6) -> Path:
    """Render the hand in named postures, random PCA postures and a few shapes, two views each."""
    rng = derive_rng(seed, "hand_sheet")
    entries: list[tuple[str, np.ndarray, np.ndarray]] = []
    for name in POSTURE_NAMES:
        entries.append((name, posture_pose(model, name), np.zeros((1, 10))))
    std = model.hands_coeffs.std(0) if model.hands_coeffs is not None else np.ones(45)
    for k in range(n_random):
        coeffs = rng.normal(size=(1, 45)) * std
        entries.append((f"PCA sample {k}", model.pca_to_pose(np.zeros((1, 3)), coeffs), np.zeros((1, 10))))
    for b, s in ((0, 2.0), (0, -2.0), (1, 2.0), (3, 2.0)):
        betas = np.zeros((1, 10))
        betas[0, b] = s
        entries.append((f"shape b{b}={s:+.0f}", posture_pose(model, "relaxed"), betas))
    n_cols = 6
    n_panels = 2 * len(entries)
    n_rows = int(np.ceil(n_panels / n_cols))
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(2.0 * n_cols, 2.0 * n_rows))
    axes = np.atleast_2d(axes)
    extent = 0.6 * float(np.ptp(model.v_template, axis=0).max())
    panel = 0
    for title, pose, betas in entries:
        out = model.forward(pose=pose, betas=betas)
        for view, R in HAND_VIEWS.items():
            ax = axes.flat[panel]
            draw_meshes(ax, [MeshLayer(out.verts[0], model.faces, SKIN)], R, f"{title} ({view})",
                        half_extent=extent)
            panel += 1
    for ax in axes.flat[panel:]:
        ax.axis("off")
    fig.suptitle(f"{model.source} {model.side} hand: {model.n_verts} verts, {len(model.faces)} faces", fontsize=9)
    fig.tight_layout()
    return _save(fig, out_path)


CATEGORY_COLORS = {
    "bottle": (0.35, 0.6, 0.45), "bowl": (0.8, 0.75, 0.6), "can": (0.7, 0.72, 0.78), "jar": (0.75, 0.55, 0.35),
    "knife": (0.6, 0.6, 0.65), "cellphone": (0.3, 0.32, 0.38), "camera": (0.35, 0.35, 0.35),
    "remote_control": (0.45, 0.4, 0.5), "mug": (0.8, 0.4, 0.35),
}


def objects_sheet(records: list[dict], load_mesh, out_path: str | os.PathLike, per_category: int = 4) -> Path:
    """A grid: one row per category, ``per_category`` instances each, at a common metric scale per row.

    ``load_mesh(record) -> trimesh.Trimesh`` loads a manifest record's mesh.
    """
    by_cat: dict[str, list[dict]] = {}
    for r in records:
        by_cat.setdefault(r["category"], []).append(r)
    cats = sorted(by_cat)
    fig, axes = plt.subplots(len(cats), per_category, figsize=(1.9 * per_category, 1.9 * len(cats)), squeeze=False)
    R = view_rotation(30, 25)
    for row, cat in enumerate(cats):
        recs = by_cat[cat][:per_category]
        meshes = [load_mesh(r) for r in recs]
        extent = 0.6 * max(float(np.ptp(m.vertices, axis=0).max()) for m in meshes)
        for col in range(per_category):
            ax = axes[row, col]
            if col >= len(meshes):
                ax.axis("off")
                continue
            m = meshes[col]
            size_cm = 100 * float(np.ptp(m.vertices, axis=0).max())
            draw_meshes(ax, [MeshLayer(np.asarray(m.vertices), np.asarray(m.faces), CATEGORY_COLORS.get(cat, (0.6,) * 3))],
                        R, f"{cat} {recs[col]['id'].split('/')[-1]} ({size_cm:.0f} cm)", half_extent=extent)
    fig.tight_layout()
    return _save(fig, out_path)


OBJECT_BLUE = (0.35, 0.55, 0.85)


def grasps_sheet(items: list[tuple[str, object, list[np.ndarray]]], hand_faces: np.ndarray,
                 out_path: str | os.PathLike, n_cols: int = 8) -> Path:
    """Each grasp from two views: items are (title, object mesh, [posed hand verts (V,3), ...])."""
    panels = []
    for title, mesh, hands in items:
        for k, hv in enumerate(hands):
            for view, R in (("a", view_rotation(35, 20)), ("b", view_rotation(215, -20))):
                panels.append((f"{title} g{k} {view}", mesh, hv, R))
    n_rows = max(1, int(np.ceil(len(panels) / n_cols)))
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(1.9 * n_cols, 1.9 * n_rows), squeeze=False)
    for ax, (title, mesh, hv, R) in zip(axes.flat, panels):
        layers = [MeshLayer(np.asarray(mesh.vertices), np.asarray(mesh.faces), OBJECT_BLUE),
                  MeshLayer(hv, hand_faces, SKIN)]
        draw_meshes(ax, layers, R, title)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    return _save(fig, out_path)


def contact_zones_sheet(model: HandModel, share: np.ndarray, zones: list[np.ndarray],
                        out_path: str | os.PathLike) -> Path:
    """The rest hand coloured by per-vertex contact share (left) and by zone (right), palm side."""
    faces = model.faces
    cmap = plt.get_cmap("inferno")
    face_share = share[faces].mean(1)
    zone_col = np.tile(np.array(SKIN), (model.n_verts, 1))
    palette = plt.get_cmap("tab10")
    for k, z in enumerate(zones):
        zone_col[z] = palette(k % 10)[:3]
    face_zone = zone_col[faces].mean(1)
    fig, axes = plt.subplots(1, 4, figsize=(10, 2.8))
    palm_view, back_view = view_rotation(0, -90), view_rotation(0, 90)
    v = model.v_template
    draw_meshes(axes[0], [MeshLayer(v, faces, cmap(np.clip(face_share / max(share.max(), 1e-9), 0, 1))[:, :3])],
                palm_view, f"contact share (max {share.max():.2f}), palm")
    draw_meshes(axes[1], [MeshLayer(v, faces, cmap(np.clip(face_share / max(share.max(), 1e-9), 0, 1))[:, :3])],
                back_view, "contact share, back")
    draw_meshes(axes[2], [MeshLayer(v, faces, face_zone)], palm_view, f"{len(zones)} zones > 8%, palm")
    draw_meshes(axes[3], [MeshLayer(v, faces, face_zone)], back_view, "zones, back")
    fig.tight_layout()
    return _save(fig, out_path)


def samples_sheet(root: str | os.PathLike, out_path: str | os.PathLike, split: str = "train",
                  max_samples: int = 16) -> Path:
    """Rows of HO / H / O / segmentation (HO) / depth (HO) with the 2-D keypoints drawn on HO."""
    import cv2

    from obman_gen.dataset.layout import sample_paths
    from obman_gen.dataset.writer import read_meta

    root = Path(root)
    metas = sorted((root / split / "meta").glob("*.pkl"))[:max_samples]
    cols = ("HO + keypoints", "H", "O", "segm HO", "depth HO")
    fig, axes = plt.subplots(max(len(metas), 1), len(cols), figsize=(2.0 * len(cols), 2.0 * max(len(metas), 1)),
                             squeeze=False)
    seg_cmap = plt.get_cmap("tab20")
    for row, mp in enumerate(metas):
        i = int(mp.stem)
        p = sample_paths(root, split, i)
        meta = read_meta(mp)
        imgs = [cv2.cvtColor(cv2.imread(str(p[k])), cv2.COLOR_BGR2RGB) for k in ("rgb", "rgb_hand", "rgb_obj")]
        segm = cv2.imread(str(p["segm"]))[..., 0]
        depth = cv2.imread(str(p["depth"]))[..., 0]
        seg_rgb = np.zeros(segm.shape + (3,))
        for lab in np.unique(segm):
            if lab:
                seg_rgb[segm == lab] = seg_cmap((int(lab) % 20) / 20)[:3]
        panels = imgs + [seg_rgb, np.where(depth > 0, 255 - depth, 0)]
        for col, (ax, img) in enumerate(zip(axes[row], panels)):
            ax.imshow(img, cmap="gray" if col == 4 else None)
            ax.axis("off")
            if row == 0:
                ax.set_title(cols[col], fontsize=7)
        kp = np.asarray(meta["coords_2d"])
        for chain in ((0, 1, 2, 3, 4), (0, 5, 6, 7, 8), (0, 9, 10, 11, 12), (0, 13, 14, 15, 16), (0, 17, 18, 19, 20)):
            axes[row, 0].plot(kp[list(chain), 0], kp[list(chain), 1], "-", lw=0.7)
        axes[row, 0].text(2, 12, f"{i} {meta.get('category', '')}", fontsize=6, color="w")
    fig.tight_layout()
    return _save(fig, out_path)


def realism_sheet(root: str | os.PathLike, out_path: str | os.PathLike, split: str = "train",
                  n: int = 32, n_cols: int = 8) -> Path:
    """A grid of HO images (hand, body, object, background) to judge realism at a glance."""
    import cv2

    from obman_gen.dataset.layout import sample_paths

    root = Path(root)
    idx = sorted(int(p.stem) for p in (root / split / "meta").glob("*.pkl"))[:n]
    n_rows = max(1, int(np.ceil(len(idx) / n_cols)))
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(1.6 * n_cols, 1.6 * n_rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, i in zip(axes.flat, idx):
        ax.imshow(cv2.cvtColor(cv2.imread(str(sample_paths(root, split, i)["rgb"])), cv2.COLOR_BGR2RGB))
    fig.subplots_adjust(wspace=0.02, hspace=0.02, left=0, right=1, top=1, bottom=0)
    return _save(fig, out_path)


