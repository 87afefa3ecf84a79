"""ResNet-18 (He et al. 2016) in plain torch, parameter-for-parameter the torchvision layout.

Module names match ``torchvision.models.resnet18`` (``conv1``, ``bn1``, ``layer1.0.conv1``,
``layer2.0.downsample.0`` ...), so a torchvision state dict loads key for key; the loader
below only unwraps containers and prefixes. No weights are ever downloaded: ImageNet
weights are used only when the user supplies a state-dict file.

Parameter counts (asserted by the tests): 11,689,512 with the 1000-class ``fc`` head,
11,176,512 headless (``num_classes=None``, the 512-d pooled feature this project uses).
"""
from __future__ import annotations

import os
from typing import Any, Mapping

import torch
from torch import nn

FEATURE_DIM = 512
N_PARAMS_HEADLESS = 11_176_512
N_PARAMS_1000 = 11_689_512


def conv3x3(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, kernel_size=3, stride=stride, padding=1, bias=False)


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.conv1 = conv3x3(cin, cout, stride)
        self.bn1 = nn.BatchNorm2d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = conv3x3(cout, cout)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(
                nn.Conv2d(cin, cout, kernel_size=1, stride=stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet18(nn.Module):
    """``forward(images (B,3,H,W)) -> (B,512)`` features, or (B,num_classes) logits with a head.

    Any input size >= 32 px works (global average pooling).
    """

    def __init__(self, num_classes: int | None = None):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        layers, cin = [], 64
        for i, (cout, stride) in enumerate([(64, 1), (128, 2), (256, 2), (512, 2)]):
            layers.append(nn.Sequential(BasicBlock(cin, cout, stride), BasicBlock(cout, cout)))
            cin = cout
        self.layer1, self.layer2, self.layer3, self.layer4 = layers
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(FEATURE_DIM, num_classes) if num_classes else None
        self.num_classes = num_classes
        for m in self.modules():  # torchvision's initialisation
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return torch.flatten(self.avgpool(x), 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.features(x)
        return f if self.fc is None else self.fc(f)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def _unwrap(obj: Any) -> Mapping[str, torch.Tensor]:
    """The tensor mapping inside a checkpoint: bare state dict, or under 'state_dict' / 'model'."""
    for key in ("state_dict", "model", "model_state_dict"):
        if isinstance(obj, Mapping) and key in obj and isinstance(obj[key], Mapping):
            return _unwrap(obj[key])
    if not isinstance(obj, Mapping):
        raise TypeError(f"not a state dict: {type(obj).__name__}")
    return obj


def torchvision_to_local(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Map torchvision-layout keys onto this module's keys.

    The layouts are identical; this strips DataParallel ``module.`` and common wrapper
    prefixes (``backbone.``, ``encoder.``, ``base_net.``) when every key carries them.
    """
    out = {str(k): v for k, v in state.items()}
    for prefix in ("module.", "backbone.", "encoder.", "base_net."):
        if out and all(k.startswith(prefix) for k in out):
            out = {k[len(prefix):]: v for k, v in out.items()}
    return out


def load_torchvision_weights(model: ResNet18, source: str | os.PathLike | Mapping[str, torch.Tensor],
                             strict: bool = True) -> dict[str, list[str]]:
    """Load ImageNet (or any torchvision-layout) weights into ``model``.

    ``source`` is a state dict or a path to one (``torch.save`` output, e.g. torchvision's
    ``resnet18-f37072fd.pth`` downloaded by the user). ``fc.*`` is dropped for a headless
    model; ``num_batches_tracked`` buffers may be missing (pre-0.4 checkpoints). With
    ``strict`` any other missing/unexpected key or shape mismatch raises ``ValueError``.
    Returns ``{'missing': [...], 'unexpected': [...], 'skipped': [...]}``.
    """
    if isinstance(source, (str, os.PathLike)):
        source = torch.load(os.fspath(source), map_location="cpu", weights_only=True)
    state = torchvision_to_local(_unwrap(source))
    own = model.state_dict()
    skipped = []
    if model.fc is None:
        skipped = [k for k in state if k.startswith("fc.")]
        state = {k: v for k, v in state.items() if not k.startswith("fc.")}
    elif "fc.weight" in state and state["fc.weight"].shape != own["fc.weight"].shape:
        raise ValueError(f"fc head shape {tuple(state['fc.weight'].shape)} != model's {tuple(own['fc.weight'].shape)}")
    bad = [f"{k}: {tuple(v.shape)} vs {tuple(own[k].shape)}" for k, v in state.items()
           if k in own and tuple(v.shape) != tuple(own[k].shape)]
    if bad:
        raise ValueError("shape mismatch loading ResNet-18 weights: " + "; ".join(bad[:5]))
    missing = [k for k in own if k not in state and not k.endswith("num_batches_tracked")]
    unexpected = [k for k in state if k not in own]
    if strict and (missing or unexpected):
        raise ValueError(f"not a torchvision ResNet-18 state dict: missing {missing[:5]}, unexpected {unexpected[:5]}")
    model.load_state_dict({k: v for k, v in state.items() if k in own}, strict=False)
    return {"missing": missing, "unexpected": unexpected, "skipped": skipped}


def resnet18(num_classes: int | None = None, weights: str | os.PathLike | Mapping | None = None) -> ResNet18:
    """A ResNet-18; ``weights``: optional torchvision-layout state dict (path or mapping)."""
    model = ResNet18(num_classes=num_classes)
    if weights is not None:
        load_torchvision_weights(model, weights)
    return model
