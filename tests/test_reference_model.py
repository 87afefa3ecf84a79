"""The reference model (obman_gen.reference): losses on hand-made cases, the ray-parity test,
ResNet-18 layout, one optimisation step, metrics on ground truth, train/resume/evaluate.

Data comes from a tiny in-memory fake dataset producing the ObManDataset dict contract from
random-but-consistent MANO hands (the embedded hand through ManoLayer) and ellipsoid objects.
"""
from __future__ import annotations

import json
import math

import pytest
import torch
import trimesh
from torch.utils.data import DataLoader, Dataset

from obman_gen.hand.torch_layer import ManoLayer
from obman_gen.reference import resnet as R
from obman_gen.reference.atlasnet import NORMALIZED_RADIUS, AtlasDecoder, icosphere, unique_edges
from obman_gen.reference.contact_loss import ContactLoss, l_alpha, points_inside_mesh
from obman_gen.reference.evaluate import baseline_predictor, evaluate, markdown_table, run_evaluation
from obman_gen.reference.losses import (HandObjectLoss, chamfer_distance, cotangent_laplacian, edge_regulariser,
                                        hand_relative_targets, laplacian_regulariser)
from obman_gen.reference.metrics import object_chamfer
from obman_gen.reference.model import HandObjectNet
from obman_gen.reference.train import collate, prepare_batch, train

pytestmark = pytest.mark.slow

torch.set_num_threads(2)


# ---------------------------------------------------------------------------
# A tiny fake ObMan dataset (the ObManDataset dict contract)

class FakeObMan(Dataset):
    """n samples: a random MANO hand ~0.5 m in front of the camera (Blender frame, -z forward) and an
    ellipsoid object near the palm; images are noise with a bright blob at the hand's projection."""

    def __init__(self, hand_model, n: int = 4, image_size: int = 64, seed: int = 0, sides=None):
        g = torch.Generator().manual_seed(seed)
        layer = ManoLayer(hand_model)
        rot = torch.randn(n, 3, generator=g) * 0.3
        pca = torch.randn(n, 30, generator=g) * 0.5
        trans = torch.tensor([0.0, 0.0, -0.5]) + torch.randn(n, 3, generator=g) * 0.02
        with torch.no_grad():
            pose = layer.pca_to_pose(rot, pca)
            self.verts, self.joints = layer(pose=pose, trans=trans)
        self.pose = pose
        centre = self.joints[:, 9] + torch.tensor([0.0, -0.04, 0.0]) + torch.randn(n, 3, generator=g) * 0.01
        radii = 0.03 + 0.02 * torch.rand(n, 3, generator=g)
        u = torch.randn(n, 600, 3, generator=g)
        u = u / u.norm(dim=-1, keepdim=True)
        self.obj = centre[:, None] + u * radii[:, None]
        self.images = torch.rand(n, 3, image_size, image_size, generator=g) * 0.3
        f = 480.0 * image_size / 256.0
        self.K = torch.tensor([[f, 0, image_size / 2], [0, f, image_size / 2], [0, 0, 1.0]])
        for i in range(n):
            c = self.joints[i, 9] * torch.tensor([1.0, -1.0, -1.0])
            px = (self.K @ c / c[2])[:2].round().long().clamp(4, image_size - 5)
            self.images[i, :, px[1] - 4:px[1] + 4, px[0] - 4:px[0] + 4] = 1.0
        self.n, self.size = n, image_size
        self.sides = sides or ["right"] * n

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        cv = torch.tensor([1.0, -1.0, -1.0])
        return {"image": self.images[i], "joints3d": self.joints[i], "joints3d_cv": self.joints[i] * cv,
                "verts3d": self.verts[i], "hand_pose": self.pose[i], "pca_pose": torch.zeros(45), "shape": torch.zeros(10),
                "obj_points": self.obj[i], "affine_transform": torch.eye(4), "obj_scale": torch.tensor(0.1),
                "K": self.K, "segm": torch.zeros(self.size, self.size, dtype=torch.long),
                "depth": torch.zeros(self.size, self.size), "side": self.sides[i], "class_id": "fake",
                "sample_id": f"fake-{i}"}


@pytest.fixture(scope="module")
def fake(hand_model):
    return FakeObMan(hand_model, n=4, image_size=64)


def sphere_mm(radius=50.0, subdivisions=3):
    v, f = icosphere(subdivisions)
    return torch.tensor(v * radius, dtype=torch.float32), torch.tensor(f)


# ---------------------------------------------------------------------------
# ResNet-18

def test_resnet18_parameter_counts():
    assert R.count_parameters(R.ResNet18()) == R.N_PARAMS_HEADLESS == 11_176_512
    assert R.count_parameters(R.ResNet18(num_classes=1000)) == R.N_PARAMS_1000 == 11_689_512
    assert R.ResNet18()(torch.rand(2, 3, 64, 64)).shape == (2, 512)


def torchvision_layout(seed=0, with_num_batches=False):
    """A torchvision resnet18 state dict written out by hand (names and shapes), random values."""
    g = torch.Generator().manual_seed(seed)
    sd = {}

    def bn(prefix, c):
        sd[f"{prefix}.weight"] = torch.rand(c, generator=g)
        sd[f"{prefix}.bias"] = torch.rand(c, generator=g)
        sd[f"{prefix}.running_mean"] = torch.rand(c, generator=g)
        sd[f"{prefix}.running_var"] = torch.rand(c, generator=g) + 0.5
        if with_num_batches:
            sd[f"{prefix}.num_batches_tracked"] = torch.tensor(7)

    sd["conv1.weight"] = torch.randn(64, 3, 7, 7, generator=g)
    bn("bn1", 64)
    cin = 64
    for li, cout in enumerate([64, 128, 256, 512], start=1):
        for b in range(2):
            p = f"layer{li}.{b}"
            c_in = cin if b == 0 else cout
            sd[f"{p}.conv1.weight"] = torch.randn(cout, c_in, 3, 3, generator=g)
            bn(f"{p}.bn1", cout)
            sd[f"{p}.conv2.weight"] = torch.randn(cout, cout, 3, 3, generator=g)
            bn(f"{p}.bn2", cout)
            if b == 0 and li > 1:
                sd[f"{p}.downsample.0.weight"] = torch.randn(cout, c_in, 1, 1, generator=g)
                bn(f"{p}.downsample.1", cout)
        cin = cout
    sd["fc.weight"] = torch.randn(1000, 512, generator=g)
    sd["fc.bias"] = torch.randn(1000, generator=g)
    return sd


def test_resnet18_loads_torchvision_state_dict(tmp_path):
    sd = torchvision_layout()
    n_params = sum(v.numel() for k, v in sd.items() if not k.endswith(("running_mean", "running_var")))
    assert n_params == 11_689_512  # the fabricated layout is torchvision's
    path = tmp_path / "resnet18.pth"
    torch.save({"module." + k: v for k, v in sd.items()}, path)  # DataParallel-style prefix
    headless = R.resnet18(weights=path)
    own = headless.state_dict()
    for k in ("conv1.weight", "bn1.running_var", "layer3.0.downsample.1.running_mean", "layer4.1.conv2.weight"):
        assert torch.equal(own[k], sd[k]), k
    full = R.ResNet18(num_classes=1000)
    info = R.load_torchvision_weights(full, torchvision_layout(with_num_batches=True))
    assert info["missing"] == [] and info["unexpected"] == []
    assert torch.equal(full.fc.weight, sd["fc.weight"])
    bad = dict(sd)
    bad["layer2.0.conv1.weight"] = torch.zeros(128, 32, 3, 3)
    with pytest.raises(ValueError, match="shape mismatch"):
        R.load_torchvision_weights(R.ResNet18(), bad)
    del bad["layer2.0.conv1.weight"], bad["layer1.0.bn1.weight"]
    with pytest.raises(ValueError, match="missing"):
        R.load_torchvision_weights(R.ResNet18(), bad)


# ---------------------------------------------------------------------------
# Ray-parity inside test

def test_points_inside_icosphere_matches_geometry_and_trimesh():
    from grasp_planner.physics import mesh_contains

    v, f = sphere_mm(0.1)  # metres
    tri = v[f].double()
    n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inradius = float(((tri[:, 0] * n).sum(-1).abs() / n.norm(dim=-1)).min())
    g = torch.Generator().manual_seed(1)
    pts = (torch.rand(3, 400, 3, generator=g) - 0.5) * 0.26
    r = pts.norm(dim=-1)
    for n_rays in (1, 3):
        inside = points_inside_mesh(pts, v.expand(3, -1, -1), f, n_rays=n_rays)
        assert inside.shape == (3, 400)
        assert inside[r < inradius].all() and not inside[r > 0.1].any()
        ref = mesh_contains(v.numpy(), f.numpy(), pts.reshape(-1, 3).numpy())
        assert (inside.reshape(-1).numpy() == ref).mean() >= 0.999
    # a translated, scaled copy and the unbatched call
    assert points_inside_mesh(torch.tensor([[1.0, 2.0, 3.05]]), v * 2 + torch.tensor([1.0, 2.0, 3.0]), f).tolist() == [True]
    assert points_inside_mesh(torch.tensor([[1.0, 2.0, 3.25]]), v * 2 + torch.tensor([1.0, 2.0, 3.0]), f).tolist() == [False]


# ---------------------------------------------------------------------------
# Contact loss

def test_repulsion_pushes_an_inside_vertex_outward():
    v, f = sphere_mm(50.0)
    hand = torch.tensor([[[20.0, 5.0, -3.0], [80.0, 0.0, 0.0]]], requires_grad=True)  # inside, outside
    loss = ContactLoss(f, zones=[], r=20.0, a=10.0, lambda_r=1.0)
    out = loss(hand, v[None])
    assert out["inside"].tolist() == [[True, False]]
    d = (v - hand[0, 0].detach()).norm(dim=-1).min()
    assert math.isclose(float(out["repulsion"].detach()), float(l_alpha(d, 20.0)), rel_tol=1e-5)
    out["contact"].backward()
    g = hand.grad[0]
    radial = hand[0, 0].detach() / hand[0, 0].detach().norm()
    assert float(-g[0] @ radial) > 0.9 * float(g[0].norm()) > 0  # descent direction points outward
    assert torch.all(g[1] == 0)  # an outside vertex is not repelled
    p = hand.detach().clone()  # gradient descent on L_R alone takes the vertex out of the object
    for _ in range(60):
        p.requires_grad_(True)
        ContactLoss(f, lambda_r=1.0)(p, v[None])["contact"].backward()
        p = (p - 5.0 * p.grad).detach()
    assert not points_inside_mesh(p[0, :1], v, f)[0]
    assert float(p[0, 0].norm()) > 45.0


def test_attraction_pulls_the_closest_zone_vertex_to_the_surface():
    v, f = sphere_mm(50.0)
    anchor = v[0] / v[0].norm()
    hand = torch.stack([anchor * 55.0, anchor * 80.0, anchor * 47.0, -anchor * 90.0])[None].clone().requires_grad_(True)
    zones = [[0, 1, 2], [3]]  # zone 0: 5 mm, 30 mm outside and one 3 mm inside (excluded); zone 1: 40 mm
    loss = ContactLoss(f, zones=zones, r=20.0, a=10.0, lambda_r=0.0)
    out = loss(hand, v[None])
    assert out["inside"][0].tolist() == [False, False, True, False]
    assert math.isclose(float(out["attraction"].detach()), 10 * math.tanh(0.5) + 10 * math.tanh(4.0), rel_tol=1e-4)
    out["contact"].backward()
    g = hand.grad[0]
    assert float(g[0] @ anchor) > 0.5  # descent moves vertex 0 toward the sphere
    assert torch.all(g[1] == 0) and torch.all(g[2] == 0)  # farther zone vertex and the inside one: no pull
    assert float(-g[3] @ anchor) > 0 and float(g[3].norm()) < float(g[0].norm())  # far zone: weak (tanh saturates)
    # lambda_R mixes the two terms
    both = ContactLoss(f, zones=zones, lambda_r=0.5)(hand.detach(), v[None])
    assert math.isclose(float(both["contact"]), 0.5 * float(both["repulsion"]) + 0.5 * float(both["attraction"]), rel_tol=1e-6)


# ---------------------------------------------------------------------------
# Object losses

def test_chamfer_is_zero_for_identical_sets_and_grows_with_a_shift():
    grid = torch.stack(torch.meshgrid(*[torch.arange(5.0)] * 3, indexing="ij"), -1).reshape(1, -1, 3)
    perm = grid[:, torch.randperm(grid.shape[1])]
    assert float(chamfer_distance(grid, perm)[0]) == 0.0
    vals = [float(chamfer_distance(grid, grid + torch.tensor([s, 0.0, 0.0]))[0]) for s in (0.1, 0.2, 0.3)]
    assert vals == pytest.approx([2 * 0.01, 2 * 0.04, 2 * 0.09], rel=1e-5)  # both directions, squared
    c = object_chamfer(grid * 1e-3, grid * 1e-3 + torch.tensor([1e-4, 0, 0]))  # metres in, 0.1 mm shift
    assert float(c["object_chamfer_mm2"][0]) == pytest.approx(0.02, rel=1e-4)
    assert float(c["object_chamfer_mm"][0]) == pytest.approx(0.1, rel=1e-4)


def test_edge_and_laplacian_regularisers_on_regular_templates():
    v0, f0 = icosphere(0)  # icosahedron: all edges equal
    e0 = torch.tensor(unique_edges(f0))
    assert float(edge_regulariser(torch.tensor(v0, dtype=torch.float32)[None], e0)) < 1e-6
    v, f = icosphere(3)
    assert len(v) == 642 and len(f) == 1280 and trimesh.Trimesh(v, f).is_watertight
    t = torch.tensor(v, dtype=torch.float32)[None] * 100.0
    edges = torch.tensor(unique_edges(f))
    noisy = t + torch.randn(t.shape, generator=torch.Generator().manual_seed(0)) * 2.0
    l2 = ((t[0, edges[:, 0]] - t[0, edges[:, 1]]) ** 2).sum(-1)
    assert float(edge_regulariser(t, edges)) < 0.15 * float(l2.mean())  # subdivided icosahedron: near-uniform edges
    assert float(edge_regulariser(t, edges)) < 0.5 * float(edge_regulariser(noisy, edges))
    L = torch.tensor(cotangent_laplacian(v, f), dtype=torch.float32)
    assert float(L.sum(1).abs().max()) < 1e-4  # constants are in the kernel
    assert float(laplacian_regulariser(t, L, reference=t[0])) == 0.0  # 'sphere' mode: 0 on the template
    assert float(laplacian_regulariser(t, L)) < float(laplacian_regulariser(noisy, L))  # 'cmr': smooth sphere minimal
    assert float(laplacian_regulariser(t + 5.0, L)) == pytest.approx(float(laplacian_regulariser(t, L)), rel=1e-4)


def test_untrained_decoder_outputs_the_template_sphere():
    dec = AtlasDecoder()
    out = dec(torch.randn(2, 512))
    assert out.shape == (2, 642, 3)
    assert torch.allclose(out.norm(dim=-1), torch.full((2, 642), NORMALIZED_RADIUS), atol=1e-6)


# ---------------------------------------------------------------------------
# Model, one optimisation step, hand-relative frame

def test_hand_relative_targets_and_model_outputs(hand_model, fake):
    b = collate([fake[0], fake[1]])
    tgt = hand_relative_targets(b["joints3d"], b["verts3d"], b["obj_points"])
    assert torch.allclose(tgt["joints"][:, 0], torch.zeros(2, 3))
    assert torch.allclose(tgt["obj_points"] - tgt["obj_trans"][:, None],
                          tgt["obj_points_norm"] * (tgt["obj_scale"][:, None] / NORMALIZED_RADIUS), atol=1e-6)
    assert torch.allclose(tgt["obj_points_norm"].norm(dim=-1).max(1).values, torch.full((2,), NORMALIZED_RADIUS))
    model = HandObjectNet(hand_model, init_trans=(0.01, -0.04, 0.0), init_scale=0.05).eval()
    with torch.no_grad():
        p = model(b["image"])
    assert p["verts"].shape == (2, hand_model.n_verts, 3) and p["joints"].shape == (2, 21, 3)
    assert torch.allclose(p["joints"][:, 0], torch.zeros(2, 3), atol=1e-7)
    assert p["obj_verts"].shape == (2, 642, 3) and p["obj_faces"].shape == (1280, 3)
    assert torch.allclose(p["obj_verts"].mean(1), torch.tensor([0.01, -0.04, 0.0]).expand(2, 3), atol=1e-5)
    assert torch.allclose((p["obj_verts"] - p["obj_trans"][:, None]).norm(dim=-1), torch.full((2, 642), 0.05), atol=1e-5)


def test_left_hands_are_mirrored_to_the_model_side(fake):
    s = dict(fake[0])
    s["side"] = "left"
    b = prepare_batch(collate([fake[0], s]), "right")
    assert torch.allclose(b["joints3d"][1], fake[0]["joints3d"] * torch.tensor([-1.0, 1.0, 1.0]))
    assert torch.allclose(b["image"][1], fake[0]["image"].flip(-1))
    assert torch.allclose(b["joints3d"][0], fake[0]["joints3d"])


def test_one_optimisation_step_lowers_the_total_loss(hand_model, fake):
    torch.manual_seed(0)
    model = HandObjectNet(hand_model, freeze_bn=True).train()  # frozen BN: the loss is a function of the weights
    dec = model.object_branch.decoder
    zones = [[int(i)] for i in hand_model.tip_vertex_ids.values()]
    crit = HandObjectLoss(dec.template, dec.faces, dec.edges, weights={"contact": 10.0},
                          contact=ContactLoss(dec.faces, zones))
    b = prepare_batch(collate([fake[i] for i in range(4)]), "right")
    tgt = hand_relative_targets(b["joints3d"], b["verts3d"], b["obj_points"])
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    loss0, terms0 = crit(model(b["image"]), tgt)
    assert set(terms0) >= {"verts", "joints", "shape", "trans", "scale", "chamfer", "chamfer_norm", "edge", "laplacian",
                           "contact", "repulsion", "attraction"}
    opt.zero_grad()
    loss0.backward()
    opt.step()
    loss1, _ = crit(model(b["image"]), tgt)
    assert float(loss1.detach()) < float(loss0.detach())


# ---------------------------------------------------------------------------
# Metrics and evaluation

def test_ground_truth_as_prediction_scores_zero(hand_model, fake):
    loader = DataLoader(fake, batch_size=3, collate_fn=collate)
    v, f = icosphere(3)

    def gt(batch, target):
        return {"joints": target["joints"], "verts": target["verts"], "obj_verts": target["obj_points"]}

    def shifted(batch, target):
        return {"joints": target["joints"] + torch.tensor([0.01, 0, 0]), "verts": target["verts"],
                "obj_verts": target["obj_points"]}

    stats = {"joints": torch.zeros(21, 3).tolist(), "verts": torch.zeros(hand_model.n_verts, 3).tolist(),
             "obj_trans": [0.0, -0.04, 0.0], "obj_scale": 0.04}
    base = baseline_predictor(stats, torch.tensor(v), torch.tensor(f), torch.as_tensor(hand_model.faces))
    res = run_evaluation({"gt": gt, "shifted": shifted, "baseline": base}, loader, physics=False)
    assert res["gt"]["n_samples"] == 4 and res["gt"]["hand_error_mm"]["n"] == 4
    assert res["gt"]["hand_error_mm"]["mean"] < 1e-6
    assert res["gt"]["object_chamfer_mm2"]["mean"] < 1e-6 and res["gt"]["object_chamfer_mm"]["mean"] < 1e-6
    assert res["shifted"]["hand_error_mm"]["mean"] == pytest.approx(10.0, rel=1e-4)  # 1 cm = 10 mm
    assert res["baseline"]["hand_error_mm"]["mean"] > 20 and res["baseline"]["object_chamfer_mm2"]["mean"] > 10
    assert "| gt | 4 |" in markdown_table(res)


def test_train_resume_and_evaluate(tmp_path, hand_model, fake):
    out = tmp_path / "run"
    kw = dict(image_size=32, batch_size=4, lr=1e-4, contact_weight=10.0, device="cpu", train_dataset=fake,
              val_dataset=fake, hand_model=hand_model, contact_zones="tips", verbose=False, max_val_batches=1)
    r1 = train(tmp_path / "unused", out, epochs=1, resume=True, **kw)
    assert (out / "checkpoints" / "epoch_0001.pt").is_file() and (out / "checkpoints" / "last.pt").is_file()
    assert (out / "loss_curves.png").stat().st_size > 1000
    first = json.loads((out / "loss_curves.json").read_text())["epochs"][0]
    r2 = train(tmp_path / "unused", out, epochs=2, resume=True, **kw)
    hist = json.loads((out / "loss_curves.json").read_text())
    assert [e["epoch"] for e in hist["epochs"]] == [1, 2] and hist["epochs"][0] == first
    assert (out / "checkpoints" / "epoch_0002.pt").is_file() and r2["epoch"] == 2
    assert "val" in hist["epochs"][1] and math.isfinite(hist["epochs"][1]["val"]["hand_error_mm"])
    ck = torch.load(out / "checkpoints" / "last.pt", weights_only=False)
    assert ck["epoch"] == 2 and ck["train_stats"]["n"] == 4 and len(ck["contact_zones"]) == 5
    assert "optimizer" in ck and "optimizer" not in torch.load(out / "checkpoints" / "epoch_0002.pt", weights_only=False)

    doc = evaluate(out / "checkpoints" / "last.pt", tmp_path / "unused", "test", dataset=fake, hand_model=hand_model,
                   batch_size=4, max_physics_samples=1, verbose=False)
    assert (out / "eval_test" / "metrics.json").is_file() and (out / "eval_test" / "metrics.md").is_file()
    m = doc["methods"]
    assert set(m) == {"model", "baseline"}
    for name in m:
        assert math.isfinite(m[name]["hand_error_mm"]["mean"]) and m[name]["hand_error_mm"]["n"] == 4
        assert m[name]["penetration_mm"]["n"] + m[name]["penetration_mm"]["n_failed"] == 1
        assert "displacement_mm" in m[name] and "intersection_cm3" in m[name]
    md = (out / "eval_test" / "metrics.md").read_text()
    assert "| model |" in md and "| baseline |" in md and "object_chamfer_mm2" in md


def test_experiment_runs_two_stages_with_control_and_resumes(tmp_path, hand_model):
    """`obman-gen experiment` on a fabricated on-disk dataset: three runs, their evaluations, the
    results table with its checks; run again, nothing is retrained or re-evaluated."""
    from obman_gen.dataset.fabricate import fabricate_dataset
    from obman_gen.reference.experiment import run_experiment

    root = tmp_path / "ds"
    for split, ids in (("train", range(8)), ("val", range(8, 10)), ("test", range(10, 14))):
        fabricate_dataset(root, split, ids, size=64, n_verts=hand_model.n_verts)
    kw = dict(epochs=1, contact_epochs=1, image_size=32, batch_size=4, max_physics_samples=1, simulate=False,
              verbose=False)
    doc = run_experiment(root, tmp_path / "run", **kw)
    rows = doc["rows"]
    assert list(rows) == ["baseline (mean pose / mean object)", "stage 1 (no contact loss)",
                          "stage 1 + more epochs, contact loss", "stage 1 + more epochs, no contact loss"]
    assert rows["stage 1 (no contact loss)"]["epochs"] == 1 and rows["stage 1 + more epochs, contact loss"]["epochs"] == 2
    assert all(math.isfinite(r["hand_error_mm"]) for r in rows.values())
    for name, r in rows.items():  # every column is read from the evaluations (simulation is off here)
        for k in ("object_chamfer_mm", "object_chamfer_mm2", "penetration_mm", "intersection_cm3"):
            assert r[k] is not None and math.isfinite(r[k]), (name, k)
    for name in ("stage1", "contact", "control"):
        assert (tmp_path / "run" / name / "eval_test" / "metrics.json").is_file()
    c = doc["checks"]["hand_error_below_baseline"]
    base, s1 = rows["baseline (mean pose / mean object)"]["hand_error_mm"], rows["stage 1 (no contact loss)"]["hand_error_mm"]
    assert c["stage1_vs_baseline"] == pytest.approx(1 - s1 / base) and c["pass"] == (1 - s1 / base >= 0.3)
    md = (tmp_path / "run" / "results.md").read_text()
    assert "| baseline (mean pose / mean object) |" in md and "target ≥ 30%" in md
    # Control and contact runs started from stage 1's weights.
    ck = torch.load(tmp_path / "run" / "contact" / "checkpoints" / "epoch_0002.pt", weights_only=False)
    assert [e["contact_weight"] for e in ck["history"]["epochs"]] == [0.0, 10.0]
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "run").rglob("*.pt")}
    metrics = {p: p.stat().st_mtime_ns for p in (tmp_path / "run").rglob("metrics.json")}
    run_experiment(root, tmp_path / "run", **kw)
    assert stamps == {p: p.stat().st_mtime_ns for p in (tmp_path / "run").rglob("*.pt")}
    assert metrics == {p: p.stat().st_mtime_ns for p in (tmp_path / "run").rglob("metrics.json")}
