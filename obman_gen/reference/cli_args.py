"""The command-line options of train / eval / experiment, apart from the torch code, so that
building the CLI's parser (``obman-gen --help``) imports nothing heavy."""
from __future__ import annotations

import argparse


def add_train_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of :func:`train_main` (for the CLI to reuse)."""
    p.add_argument("dataset_root")
    p.add_argument("out_dir")
    p.add_argument("--image-size", dest="image_size", type=int, default=256)
    p.add_argument("--batch-size", dest="batch_size", type=int, default=8)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--contact-weight", dest="contact_weight", type=float, default=0.0)
    p.add_argument("--lambda-r", dest="lambda_r", type=float, default=0.5)
    p.add_argument("--contact-zones", dest="contact_zones", default=None, help="contact_zones.json, or 'tips'")
    p.add_argument("--contact-reduction", dest="contact_reduction", choices=("sum", "mean"), default="sum")
    p.add_argument("--pretrained", default=None, help="torchvision ResNet-18 state dict (.pth)")
    p.add_argument("--freeze-bn", dest="freeze_bn", action=argparse.BooleanOptionalAction, default=None)
    p.add_argument("--object-mode", dest="object_mode", choices=("joint", "normalized", "hand_relative"), default="joint")
    p.add_argument("--no-resume", dest="resume", action="store_false", default=True)
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-workers", dest="num_workers", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps-per-epoch", dest="max_steps_per_epoch", type=int, default=None)
    p.add_argument("--mano-dir", dest="mano_dir", default=None)
    return p


def add_eval_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("checkpoint")
    p.add_argument("dataset_root")
    p.add_argument("--split", default="test")
    p.add_argument("--out-dir", dest="out_dir", default=None)
    p.add_argument("--batch-size", dest="batch_size", type=int, default=8)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-physics", dest="physics", action="store_false", default=True)
    p.add_argument("--no-simulate", dest="simulate", action="store_false", default=True)
    p.add_argument("--max-samples", dest="max_samples", type=int, default=None)
    p.add_argument("--max-physics-samples", dest="max_physics_samples", type=int, default=None)
    p.add_argument("--num-workers", dest="num_workers", type=int, default=0)
    return p


def add_experiment_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("dataset_root")
    p.add_argument("run_dir")
    p.add_argument("--epochs", type=int, default=20, help="stage 1 epochs (no contact loss)")
    p.add_argument("--contact-epochs", dest="contact_epochs", type=int, default=5)
    p.add_argument("--contact-weight", dest="contact_weight", type=float, default=10.0)
    p.add_argument("--no-control", dest="control", action="store_false", default=True)
    p.add_argument("--image-size", dest="image_size", type=int, default=128)
    p.add_argument("--batch-size", dest="batch_size", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--split", default="test")
    p.add_argument("--num-workers", dest="num_workers", type=int, default=0)
    p.add_argument("--max-physics-samples", dest="max_physics_samples", type=int, default=100)
    p.add_argument("--no-simulate", dest="simulate", action="store_false", default=True)
    p.add_argument("--no-augment", dest="augment", action="store_false", default=True)
    p.add_argument("--contact-reduction", dest="contact_reduction", choices=("sum", "mean"), default="sum")
    p.add_argument("--seed", type=int, default=0)
    return p
