"""Textures: hand skin library and split, texture folders, skin-tone matching, object and body textures."""
from __future__ import annotations

import numpy as np
import pytest

from obman_gen.textures import (TextureError, TextureFolder, body_texture, closest_textures, hand_texels,
                                match_hand_texture, mean_skin_color, object_texture, object_texture_for_mesh,
                                rasterize_uv, sample_texture, shift_hsv, skin_mask, skin_texture, split_subjects,
                                subjects_library)
from obman_gen.textures.color import hsv_to_rgb, rgb_to_hsv, srgb_to_lab

SIZE = 128  # small textures keep the suite fast; the painter is resolution-independent


@pytest.fixture(scope="module")
def library():
    return subjects_library(24, seed=0)


@pytest.fixture(scope="module")
def textures(library, hand_model):
    return [skin_texture(s, SIZE, np.random.default_rng(i), model=hand_model) for i, s in enumerate(library)]


@pytest.fixture(scope="module")
def atlas(hand_model):
    return hand_texels(SIZE, hand_model)


def _lab_at(tex, ht, sel):
    return srgb_to_lab(tex[ht.raster.rows[sel], ht.raster.cols[sel]]).mean(0)


# --------------------------------------------------------------------------- rasteriser


def test_rasterize_uv_covers_triangles_and_interpolates():
    vt = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    ft = np.array([[0, 1, 2]])
    r = rasterize_uv(vt, ft, 64)
    assert abs(len(r.rows) - 64 * 64 / 2) < 64 + 1  # half the square, up to the diagonal
    np.testing.assert_allclose(r.interpolate(vt, ft), r.uv, atol=1e-9)
    # Overlap: with a priority the texel goes to the larger key.
    ft2 = np.array([[0, 1, 2], [0, 1, 2]])
    r2 = rasterize_uv(vt, ft2, 16, priority=np.array([0.0, 1.0]))
    assert set(r2.face.tolist()) == {1}
    tex = np.zeros((4, 4, 3), np.uint8)
    tex[0, :] = 255  # top row is v = 1
    assert sample_texture(tex, np.array([[0.5, 0.99]]))[0, 0] > 200
    assert sample_texture(tex, np.array([[0.5, 0.01]]))[0, 0] < 1


# --------------------------------------------------------------------------- skin


def test_skin_texture_shape_dtype_and_determinism(library, hand_model):
    a = skin_texture(library[3], SIZE, np.random.default_rng(7), model=hand_model)
    b = skin_texture(library[3], SIZE, np.random.default_rng(7), model=hand_model)
    c = skin_texture(library[3], SIZE, np.random.default_rng(8), model=hand_model)
    assert a.shape == (SIZE, SIZE, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)  # rng varies the texture (another "scan" of the subject)
    assert np.array_equal(skin_texture(library[3], SIZE, model=hand_model),
                          skin_texture(library[3], SIZE, model=hand_model))  # default rng from the subject
    assert subjects_library(24, seed=0) == library
    assert subjects_library(24, seed=1) != library


def test_library_spans_fitzpatrick_and_tones_decrease(library, textures, atlas):
    assert [s.fitzpatrick for s in library] == sorted(s.fitzpatrick for s in library)
    assert {s.fitzpatrick for s in library} == set(range(1, 7))
    light = [s.lightness for s in library]
    assert all(x > y for x, y in zip(light, light[1:]))
    assert light[0] > 65 and light[-1] < 35
    # Measured on the painted textures: mean dorsal L* per type decreases from I to VI.
    dors = np.flatnonzero((atlas.side > 0.6) & (atlas.nail > 1.3))
    measured = np.array([_lab_at(t, atlas, dors)[0] for t in textures])
    per_type = [measured[[i for i, s in enumerate(library) if s.fitzpatrick == k]].mean() for k in range(1, 7)]
    assert all(x > y + 3 for x, y in zip(per_type, per_type[1:])), per_type


def test_palm_lighter_than_dorsum_for_every_subject(library, textures, atlas):
    dors = np.flatnonzero((atlas.side > 0.6) & (atlas.nail > 1.3))
    palm = np.flatnonzero(atlas.side < -0.6)
    for s, t in zip(library, textures):
        ld, lp = _lab_at(t, atlas, dors), _lab_at(t, atlas, palm)
        assert lp[0] > ld[0] + 1.5, (s.subject_id, lp, ld)
        if s.fitzpatrick >= 5:  # much lighter on dark skin
            assert lp[0] > ld[0] + 10, (s.subject_id, lp, ld)


def test_nails_at_nail_uv_centres(library, hand_model):
    size = 256  # nails are ~10 mm long: a few texels at 128
    atlas = hand_texels(size, hand_model)
    nails = hand_model.extras["obman_gen"]["uv_layout"]["nails"]
    assert len(set(atlas.nail_finger[atlas.nail < 1].tolist())) == 5
    uv = atlas.raster.uv
    for s in library[::4]:
        t = skin_texture(s, size, np.random.default_rng(0), model=hand_model)
        for name, c in nails.items():
            d = np.linalg.norm(uv - np.asarray(c), axis=1)
            i = int(np.argmin(d))
            assert atlas.nail[i] < 0.5, name  # the layout's nail centre is inside the painted nail
            centre = np.flatnonzero((d < 2.5 / size) & (atlas.nail < 0.8))
            ring = (atlas.nail > 1.4) & (atlas.nail < 2.2) & (atlas.nail_finger == atlas.nail_finger[i]) \
                & (atlas.side > 0.3)
            de = np.linalg.norm(_lab_at(t, atlas, centre) - _lab_at(t, atlas, ring))
            assert de > 5.0, (s.subject_id, name, de)


def test_skin_mask_excludes_background_and_nails(atlas):
    m = atlas.skin_mask
    assert np.array_equal(m, skin_mask(SIZE))
    assert 0.1 < m.mean() < 0.5
    assert not (m & atlas.nail_mask).any()


def test_left_hand_shares_the_atlas(left_hand_model, hand_model):
    r = hand_texels(SIZE, hand_model)
    lft = hand_texels(SIZE, left_hand_model)
    assert len(r.P) == len(lft.P)
    np.testing.assert_allclose(np.abs(r.palm_st), np.abs(lft.palm_st), atol=1e-6)
    assert np.array_equal(r.nail < 1, lft.nail < 1)


# --------------------------------------------------------------------------- split


def test_split_subjects_14_3_3_disjoint_deterministic():
    subs = subjects_library(20, seed=3)
    sp = split_subjects(subs)
    assert {k: len(v) for k, v in sp.items()} == {"train": 14, "val": 3, "test": 3}
    ids = [s.subject_id for v in sp.values() for s in v]
    assert len(ids) == len(set(ids)) == 20
    rev = split_subjects(subs[::-1])
    assert {k: [s.subject_id for s in v] for k, v in rev.items()} == \
        {k: [s.subject_id for s in v] for k, v in sp.items()}
    for name in ("val", "test"):  # stratified: light and dark in every split
        types = [s.fitzpatrick for s in sp[name]]
        assert min(types) <= 3 and max(types) >= 4
    sp24 = split_subjects(subjects_library(24))
    assert {k: len(v) for k, v in sp24.items()} == {"train": 16, "val": 4, "test": 4}


# --------------------------------------------------------------------------- texture folders


def _write(path, img):
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), img)


def test_texture_folder_by_subject(tmp_path):
    rng = np.random.default_rng(0)
    for s in range(20):
        for k in range(2):
            _write(tmp_path / f"person{s:02d}" / f"scan{k}.png", rng.integers(0, 255, (8, 8, 3), dtype=np.uint8))
    _write(tmp_path / "person00" / "gray.png", np.full((8, 8), 77, np.uint8))
    _write(tmp_path / "person00" / "deep.png", np.full((8, 8, 3), 65535, np.uint16))
    _write(tmp_path / "person00" / "alpha.png", np.full((8, 8, 4), 200, np.uint8))
    lib = TextureFolder(tmp_path)
    assert lib.by_subject and len(lib.subjects) == 20 and len(lib) == 43
    by_split = {name: {lib.subject_of(p) for p in lib.split(name)} for name in ("train", "val", "test")}
    assert [len(by_split[n]) for n in ("train", "val", "test")] == [14, 3, 3]
    assert not (by_split["train"] & by_split["val"]) and not (by_split["val"] & by_split["test"])
    assert sum(len(lib.split(n)) for n in ("train", "val", "test")) == len(lib)
    for name in ("gray.png", "deep.png", "alpha.png", "scan0.png"):
        img = lib.load(tmp_path / "person00" / name)
        assert img.shape == (8, 8, 3) and img.dtype == np.uint8
    assert lib.load(tmp_path / "person00" / "gray.png")[0, 0].tolist() == [77, 77, 77]
    assert lib.load(tmp_path / "person00" / "deep.png")[0, 0].tolist() == [255, 255, 255]
    assert TextureFolder(tmp_path).split("val") == lib.split("val")  # deterministic


def test_texture_folder_flat_and_errors(tmp_path):
    rng = np.random.default_rng(1)
    for k in range(30):
        _write(tmp_path / f"t{k:02d}.jpg", rng.integers(0, 255, (8, 8, 3), dtype=np.uint8))
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    (tmp_path / "empty.jpg").write_bytes(b"")
    lib = TextureFolder(tmp_path)
    assert not lib.by_subject and lib.subjects == []
    assert sum(len(lib.split(n)) for n in ("train", "val", "test")) == len(lib) == 32
    assert len(lib.split("train")) > len(lib.split("val"))
    with pytest.raises(TextureError, match="broken.png"):
        lib.load(tmp_path / "broken.png")
    with pytest.raises(TextureError, match="empty.jpg"):
        lib.load("empty.jpg")
    with pytest.raises(ValueError):
        lib.split("holdout")
    with pytest.raises(FileNotFoundError):
        TextureFolder(tmp_path / "missing")


# --------------------------------------------------------------------------- tone matching


def _swatch(rgb, n=16):
    return np.broadcast_to(np.asarray(rgb, np.uint8), (n, n, 3)).copy()


def test_match_identical_face_colour_picks_it_without_shift():
    cols = [(230, 190, 170), (200, 150, 120), (150, 100, 70), (90, 60, 45), (60, 40, 30), (215, 170, 140)]
    texs = [_swatch(c) for c in cols]
    face = np.array(cols[2], np.uint8)
    assert 2 in closest_textures(face, [mean_skin_color(t) for t in texs], k=3)
    assert closest_textures(face, [mean_skin_color(t) for t in texs], k=3)[0] == 2
    seen = set()
    for seed in range(20):
        i, out = match_hand_texture(face, texs, np.random.default_rng(seed), k=3)
        seen.add(i)
        if i == 2:
            assert np.abs(out.astype(int) - texs[2].astype(int)).max() <= 1
    assert 2 in seen and len(seen) <= 3
    i, out = match_hand_texture(face, texs, np.random.default_rng(0), k=1)
    assert i == 2 and np.abs(out.astype(int) - texs[2].astype(int)).max() <= 1
    # Candidates given as mean colours work the same way.
    i, col = match_hand_texture(face, [np.array(c, np.uint8) for c in cols], np.random.default_rng(0), k=1)
    assert i == 2 and np.abs(col.astype(int) - np.array(cols[2])).max() <= 1


def test_darker_face_darkens_the_texture(textures):
    mask = skin_mask(SIZE)
    tex = textures[6]
    m = mean_skin_color(tex, mask)
    face = np.clip(m * 0.6, 0, 1)
    i, out = match_hand_texture(face, [tex], np.random.default_rng(0), k=3, masks=mask)
    assert i == 0 and out.dtype == np.uint8 and out.shape == tex.shape
    m2 = mean_skin_color(out, mask)
    assert rgb_to_hsv(m2)[2] < rgb_to_hsv(m)[2] * 0.7
    np.testing.assert_allclose(rgb_to_hsv(m2)[2], rgb_to_hsv(face)[2], atol=0.03)
    # Partial strength moves part of the way.
    half = mean_skin_color(shift_hsv(tex, m, face, strength=0.5), mask)
    assert rgb_to_hsv(m2)[2] < rgb_to_hsv(half)[2] < rgb_to_hsv(m)[2]


def test_hue_wraparound_near_red():
    reddish = hsv_to_rgb([0.985, 0.5, 0.7])   # just below 1 (magenta side of red)
    far = hsv_to_rgb([0.12, 0.5, 0.7])        # orange-yellow: farther in hue
    face = hsv_to_rgb([0.01, 0.5, 0.7])       # just above 0
    means = [far, reddish]
    assert closest_textures(face, means, k=1)[0] == 1
    i, out = match_hand_texture(face, [_swatch((far * 255).round()), _swatch((reddish * 255).round())],
                                np.random.default_rng(0), k=1)
    assert i == 1
    h = rgb_to_hsv(out[0, 0])[0]
    assert min(abs(h - 0.01), 1 - abs(h - 0.01)) < 0.01  # rotated across 0, not the long way round


def test_mean_skin_color_ignores_flat_background():
    img = np.zeros((32, 32, 3), np.uint8)
    img[:] = (0, 0, 0)
    img[8:24, 8:24] = (200, 150, 120)
    np.testing.assert_allclose(mean_skin_color(img) * 255, (200, 150, 120), atol=1)
    img[:] = (40, 200, 40)  # a flat non-black fill covering > 20%
    img[4:28, 4:28] = (200, 150, 120)
    img[0:4, 0:4] = (190, 140, 110)
    assert abs(mean_skin_color(img)[1] * 255 - 150) < 5


# --------------------------------------------------------------------------- objects and bodies


@pytest.fixture(scope="module")
def meshes():
    from obman_gen.objects.procedural import category_names, generate

    return {c: generate(c, np.random.default_rng(11)) for c in category_names()}


def test_object_textures_for_every_category(meshes):
    for c, m in meshes.items():
        a = object_texture_for_mesh(m, np.random.default_rng(5), 128)
        b = object_texture_for_mesh(m, np.random.default_rng(5), 128)
        assert a.shape == (128, 128, 3) and a.dtype == np.uint8, c
        assert np.array_equal(a, b), c
        assert a.std() > 1.0, c  # not a flat fill


def test_object_parts_get_their_own_materials(meshes):
    m = meshes["can"]
    md = m.metadata
    tex = object_texture_for_mesh(m, np.random.default_rng(2), 128)
    r = rasterize_uv(md["vt"], md["ft"], 128)
    part = np.asarray(md["part_ids"])[r.face]
    names = md["part_names"]
    col = tex[r.rows, r.cols].astype(float)
    label, end = col[part == names.index("label")], col[part == names.index("end")]
    assert label.std(0).mean() > end.std(0).mean()  # printed vs plain brushed metal
    # Brushed aluminium ends are nearly grey.
    hsv = rgb_to_hsv(end.mean(0) / 255)
    assert hsv[1] < 0.1 and hsv[2] > 0.6


def test_object_texture_tiled_uvs_and_no_parts(meshes):
    m = meshes["mug"]
    md = m.metadata
    tiled = md["vt"] + np.array([2.0, -1.0])  # whole tiles away: same texels under a repeating sampler
    a = object_texture("mug", None, "ceramic", np.random.default_rng(0), 64, vertices=m.vertices, faces=m.faces,
                       vt=tiled, ft=md["ft"])
    b = object_texture("mug", None, "ceramic", np.random.default_rng(0), 64, vertices=m.vertices, faces=m.faces,
                       vt=md["vt"], ft=md["ft"])
    assert a.shape == (64, 64, 3) and np.abs(a.astype(int) - b.astype(int)).max() <= 2


def test_object_texture_without_geometry_and_unknown_parts():
    for c in ("bottle", "can", "jar", "bowl", "mug", "knife", "cellphone", "camera", "remote_control", "teapot"):
        t = object_texture(c, None if c == "teapot" else ["body"], "plastic", np.random.default_rng(0), 64)
        assert t.shape == (64, 64, 3) and t.dtype == np.uint8
    t = object_texture("bottle", ["body", "label", "cap"], "glass", np.random.default_rng(0), 64)
    assert np.abs(t[10].astype(int) - t[-5].astype(int)).sum() > 0  # cap band differs from the body


def test_body_textures():
    kinds = set()
    for k in range(8):
        t = body_texture(np.random.default_rng(k), 64)
        assert t.shape == (64, 64, 3) and t.dtype == np.uint8
        assert np.array_equal(t, body_texture(np.random.default_rng(k), 64))
    from obman_gen.textures import FABRICS

    for kind in FABRICS:
        kinds.add(body_texture(np.random.default_rng(0), 32, kind=kind).mean())
    assert len(kinds) > 3
    with pytest.raises(ValueError):
        body_texture(np.random.default_rng(0), 32, kind="velvet")
