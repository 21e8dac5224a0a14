"""``rina-logs train rina|mlp DATASET --out MODEL``: train RINA (Algorithm 1) or the MLP baseline."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rina_logs.commands import command_help
from rina_logs.commands.outputs import check_new_folder
from rina_logs.datasets import load_dataset
from rina_logs.models.train import ADAPT_SAMPLING, KINDS, TrainConfig

_DEFAULTS = TrainConfig()


def register(sub: Any) -> None:
    """Add the ``train`` subcommand."""
    p = sub.add_parser(
        "train", help=command_help("train"),
        description="Train on a dataset from `rina-logs dataset build`. Writes MODEL/model.safetensors, "
                    "mixing.safetensors, config.json, loss.csv and loss.png. Uses CUDA when present (--device).",
    )  # fmt: skip
    p.add_argument("kind", choices=KINDS, help="rina: basis network + discriminator; mlp: Eq. (1) baseline")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--out", required=True, metavar="MODEL", help="output model folder")
    p.add_argument("--steps", type=int, default=_DEFAULTS.steps, help=f"optimiser steps ({_DEFAULTS.steps})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads (default: $RINA_LOGS_THREADS, else 1, which stays fast when other work "
                   "shares the cores; 0: torch's default of one per core)")  # fmt: skip
    for name, help_text in (
        ("batch", "training batch B_T"),
        ("adapt_batch", "adaptation batch B_A (rina)"),
        ("lr", "Adam learning rate of Psi / the MLP"),
        ("disc_lr", "Adam learning rate of zeta"),
        ("spectral_bound", "per-layer spectral-norm bound kappa"),
        ("gamma", "Frobenius bound of M (normalised y units)"),
        ("lam", "discriminator weight lambda"),
        ("disc_prob", "probability delta of a zeta step"),
        ("ridge", "ridge rho of the M* solve"),
        ("eval_every", "steps between loss-curve points, 0: about 50 points"),
    ):
        default = getattr(_DEFAULTS, name)
        p.add_argument(
            f"--{name.replace('_', '-')}",
            dest=name,
            type=type(default),
            default=default,
            help=f"{help_text} ({default})",
        )
    p.add_argument(
        "--adapt-sampling", dest="adapt_sampling", choices=ADAPT_SAMPLING, default=_DEFAULTS.adapt_sampling,
        help=f"how B_A is drawn from the condition (rina): random rows, or one time window of consecutive rows "
             f"({_DEFAULTS.adapt_sampling})",
    )  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace an existing model folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train, save and print a summary; return the exit code."""
    from rina_logs._api import train_to_folder
    from rina_logs.models.threads import apply_threads

    check_new_folder(Path(args.out), force=args.force, inputs=[args.dataset])  # before minutes of training
    apply_threads(args.threads)
    keys = (
        "steps",
        "seed",
        "device",
        "batch",
        "adapt_batch",
        "lr",
        "disc_lr",
        "spectral_bound",
        "gamma",
        "lam",
        "disc_prob",
        "ridge",
        "adapt_sampling",
        "eval_every",
    )
    cfg = TrainConfig(kind=args.kind, **{k: getattr(args, k) for k in keys})
    ds = load_dataset(args.dataset)
    result, out = train_to_folder(ds, args.out, cfg, overwrite=args.force)
    s = result.summary
    small = {k: v for k, v in s["adapt_batch_used"].items() if v < cfg.adapt_batch}
    if small:
        print(f"note: B_A capped at half the train rows of short conditions: {small} (adapt_batch {cfg.adapt_batch})")
    print(
        f"{args.kind}: {s['steps']} steps in {s['seconds']:.1f} s on {s['device']} "
        f"({s['samples_per_s']:.0f} samples/s); final train {s['final']['mse']:.4f}, "
        f"val {s['final']['val_mse']:.4f} (normalised y); "
        + (f"M* clipped at gamma in {100 * s['clipped_fraction']:.0f} % of steps; " if args.kind == "rina" else "")
        + f"wrote {out}"
    )
    return 0
