"""Model checkpoints (MODEL/model.safetensors + MODEL/config.json) and the inference API other stages use.

``load_model(path) -> TrainedModel`` is the stable entry point: ``.basis(X_raw)`` (RINA, (N, 16)),
``.predict(X_raw)`` ((N, 12); for RINA Ψ(x)·M with M the least-squares fit over all training data unless an
M is passed — the non-adaptive RINA prediction), and single-sample ``.basis_one`` / ``.predict_one`` on
pre-extracted float64 numpy weights (no torch) for closed-loop use at control rate. Normalisation is inside.
"""

from __future__ import annotations

import dataclasses
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rina_logs._optional import requires_extra
from rina_logs._version import __version__
from rina_logs.datasets import Dataset, DatasetMeta
from rina_logs.errors import ModelError, OutputExists
from rina_logs.files import atomic_write_bytes
from rina_logs.models.train import TrainResult
from rina_logs.run import FloatArray, Run, RunMeta

with requires_extra("train"):
    from safetensors import SafetensorError
    from safetensors.numpy import load as st_load
    from safetensors.numpy import save as st_save
    from safetensors.torch import save as st_save_torch

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CHECKPOINT_FORMAT = 1
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
_NET = {"rina": "psi", "mlp": "mlp"}


def _curves_csv(curves: list[dict[str, float]]) -> bytes:
    keys = list(curves[0]) if curves else ["step"]
    lines = [",".join(keys)] + [",".join(f"{row[k]:.6g}" for k in keys) for row in curves]
    return ("\n".join(lines) + "\n").encode()


def _curves_png(curves: list[dict[str, float]], title: str, kind: str) -> bytes:
    fig = loss_figure(curves, title, kind)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def loss_figure(curves: list[dict[str, float]], title: str, kind: str) -> Figure:
    """Return the loss-curve figure of a training run (train and validation loss per logged step, log scale)."""
    # a bare Figure on an Agg canvas: pyplot's global backend stays what the caller chose (a notebook's inline
    # backend stopped showing figures once training had called matplotlib.use("Agg"))
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator

    fig = Figure(figsize=(6, 3.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    steps = [r["step"] for r in curves]
    train_label, val_label = (("train (B_T, M* fitted on B_A)", "validation (M fitted on a B_A of it)")
                              if kind == "rina" else ("train (batch B_T)", "validation"))  # fmt: skip
    marker = "o" if len(curves) <= 30 else None  # few points: show where they are
    ax.plot(steps, [r["mse"] for r in curves], marker=marker, ms=3, label=train_label)
    ax.plot(steps, [r["val_mse"] for r in curves], marker=marker, ms=3, label=val_label)
    ax.set_yscale("log")
    # plain numbers on the log axis ("2", "0.5"), not matplotlib's "2×10⁰"; minor ticks labelled only when
    # the curve spans less than a decade, where there would be no major tick to read otherwise
    plain = FuncFormatter(lambda v, _pos: f"{v:g}")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    ax.yaxis.set_minor_formatter(plain)
    ax.set_xlabel("step")
    ax.set_ylabel("mean Σ_j ((y_j − ŷ_j) / σ_j)²")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    return fig


def save_model(result: TrainResult, ds: Dataset, out: str | Path, *, overwrite: bool = False) -> Path:
    """Write the checkpoint folder ``out`` (weights, config, loss curves CSV/PNG) and return it."""
    target = Path(out)
    if target.exists() and any(target.iterdir()) and not overwrite:
        raise OutputExists("model folder exists and is not empty", path=target)
    if target.resolve() == ds.path.resolve():
        raise OutputExists("refusing to write a model into its dataset folder", path=target, replaceable=False)
    tensors = {f"{name}.{k}": v.detach().contiguous() for name, net in result.nets.items()
               for k, v in net.state_dict().items()}  # fmt: skip
    blob = st_save_torch(tensors)
    extra = {k: np.ascontiguousarray(v) for k, v in result.mixing.items()}
    norm = ds.meta.normalisation
    extra |= {"x_mean": np.asarray(norm["x_mean"]), "x_std": np.asarray(norm["x_std"])}
    config: dict[str, Any] = {
        "format": CHECKPOINT_FORMAT, "version": __version__, "kind": result.config.kind,
        "features": ds.meta.features, "feature_names": ds.meta.feature_names, "joints": ds.meta.joints,
        "conditions": ds.meta.conditions, "robot": ds.meta.robot, "dataset_hash": ds.meta.dataset_hash,
        "dataset_path": str(ds.path), "normalisation": norm,
        "hyperparameters": dataclasses.asdict(result.config), "training": result.summary,
        # twin code that recorded the training runs (none for field data): a closed loop in another twin warns
        "twin_versions": sorted({str(r["twin_version"]) for r in ds.meta.runs if r.get("twin_version")}),
    }  # fmt: skip
    atomic_write_bytes(target / WEIGHTS, blob)
    atomic_write_bytes(target / "mixing.safetensors", st_save(extra))
    atomic_write_bytes(target / CONFIG, json.dumps(config, indent=1).encode())
    atomic_write_bytes(target / "loss.csv", _curves_csv(result.curves))
    atomic_write_bytes(
        target / "loss.png", _curves_png(result.curves, f"{result.config.kind} on {ds.path.name}", result.config.kind)
    )
    return target


@dataclass
class TrainedModel:
    """A loaded model: numpy weights, normalisation, and what it was trained on."""

    kind: str
    features: str
    feature_names: list[str]
    joints: list[str]
    conditions: list[str]
    robot_name: str
    robot_sha256: str
    dataset_hash: str
    config: dict[str, Any]
    x_mean: FloatArray
    x_std: FloatArray
    layers: list[tuple[FloatArray, FloatArray]]  # (W (in, out), b (out,)), ReLU between
    mixing: dict[str, FloatArray] = field(default_factory=dict)
    path: Path | None = None

    @property
    def n_basis(self) -> int:
        """Return the number of basis functions (RINA) including the constant one."""
        return int(self.layers[-1][1].shape[0]) + 1

    @property
    def gamma(self) -> float:
        """Return the Frobenius bound γ on M used in training."""
        return float(self.config["hyperparameters"]["gamma"])

    @property
    def y_scale(self) -> FloatArray:
        """Return σ_y per joint of the training data; training bounds ‖M / σ_y‖_F (column-wise) by γ."""
        return np.asarray(self.config["normalisation"]["y_std"], dtype=np.float64)

    @property
    def ridge(self) -> float:
        """Return the ridge ρ of the M* solve used in training."""
        return float(self.config["hyperparameters"]["ridge"])

    def _forward(self, x_raw: FloatArray) -> FloatArray:
        x = np.asarray(x_raw, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.feature_names):
            raise ModelError(f"model expects X of shape (N, {len(self.feature_names)}) ({self.features!r} features), "
                             f"got {x.shape}", path=self.path)  # fmt: skip
        h = (x - self.x_mean) / self.x_std
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < len(self.layers) - 1:
                np.maximum(h, 0.0, out=h)
        return h

    def basis(self, x_raw: FloatArray) -> FloatArray:
        """Return Z = Ψ(x) (N, n_basis), last column 1 (RINA models only)."""
        self._require("rina", "basis")
        h = self._forward(x_raw)
        return np.hstack([h, np.ones((len(h), 1))])

    def predict(self, x_raw: FloatArray, mixing: FloatArray | None = None) -> FloatArray:
        """Return Ŷ (N, 12): the MLP output, or for RINA Ψ(x)·M (M given, else the all-training-data fit)."""
        if self.kind == "mlp":
            return self._forward(x_raw)
        m = self.mixing["M_all"] if mixing is None else np.asarray(mixing, dtype=np.float64)
        return self.basis(x_raw) @ m

    def _forward_one(self, x: FloatArray) -> FloatArray:
        h = (x - self.x_mean) / self.x_std
        last = len(self.layers) - 1
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < last:
                h = np.maximum(h, 0.0)
        return h

    def basis_one(self, x: FloatArray) -> FloatArray:
        """Return Ψ(x) (n_basis,) for one raw feature vector (numpy only, for the control loop)."""
        if self.kind != "rina":
            self._require("rina", "basis_one")
        h = self._forward_one(x)
        out = np.empty(len(h) + 1)
        out[:-1] = h
        out[-1] = 1.0
        return out

    def predict_one(self, x: FloatArray, mixing: FloatArray | None = None) -> FloatArray:
        """Return ŷ (12,) for one raw feature vector (MLP output, or Ψ(x)·M for RINA)."""
        if self.kind == "rina":
            out: FloatArray = self.basis_one(x) @ (self.mixing["M_all"] if mixing is None else mixing)
            return out
        return self._forward_one(x)

    def _require(self, kind: str, what: str) -> None:
        if self.kind != kind:
            raise ModelError(f"{what}() needs a {kind!r} model; this one is {self.kind!r}", path=self.path)

    def check_compatible(self, other: Run | RunMeta | Dataset | DatasetMeta) -> None:
        """Raise ModelError unless ``other`` (a Run, its meta, a dataset or its meta) fits this model."""
        if isinstance(other, Dataset):
            other = other.meta
        if isinstance(other, DatasetMeta):
            if other.features != self.features or other.feature_names != self.feature_names:
                raise ModelError(
                    f"model uses features {self.features!r} ({len(self.feature_names)}), the dataset "
                    f"has {other.features!r} ({len(other.feature_names)})",
                    path=self.path,
                )
            name, sha, joints = other.robot["name"], other.robot["model_sha256"], list(other.joints)
        else:
            meta = other.meta if isinstance(other, Run) else other
            name, sha, joints = meta.robot.name, meta.robot.model_sha256, list(meta.robot.joint_names)
        if name != self.robot_name or (sha and self.robot_sha256 and sha != self.robot_sha256):
            raise ModelError(
                f"model was trained for robot {self.robot_name!r} (model sha256 {self.robot_sha256[:12]}); "
                f"the data is for {name!r} (sha256 {sha[:12]})",
                path=self.path,
            )
        if joints != self.joints:
            raise ModelError(f"model joints {self.joints} differ from the data's {joints}", path=self.path)


def _layers(tensors: dict[str, np.ndarray], prefix: str, path: Path) -> list[tuple[FloatArray, FloatArray]]:
    idx = sorted({int(k.split(".")[2]) for k in tensors if k.startswith(f"{prefix}.net.")})
    if not idx:
        raise ModelError(f"weights file has no tensors '{prefix}.net.*'", path=path)
    return [(tensors[f"{prefix}.net.{i}.weight"].astype(np.float64).T.copy(),
             tensors[f"{prefix}.net.{i}.bias"].astype(np.float64)) for i in idx]  # fmt: skip


def load_model(path: str | Path) -> TrainedModel:
    """Return the model in checkpoint folder ``path`` (weights via safetensors, never pickle)."""
    root = Path(path)
    cfg_path = root / CONFIG
    if not cfg_path.is_file() or not (root / WEIGHTS).is_file():
        raise ModelError(f"not a model folder: needs {WEIGHTS} and {CONFIG}", path=root)
    try:
        cfg = json.loads(cfg_path.read_text())
        tensors = st_load((root / WEIGHTS).read_bytes())
        extra = st_load((root / "mixing.safetensors").read_bytes())
        kind = cfg["kind"]
        if kind not in _NET:
            raise ModelError(f"unknown model kind {kind!r}; known: {sorted(_NET)}", path=cfg_path)
        layers = _layers(tensors, _NET[kind], root / WEIGHTS)
        if kind == "mlp":  # trained on y/σ_y: fold σ_y into the output layer so predict() is in N·m
            y_std = np.asarray(cfg["normalisation"]["y_std"], dtype=np.float64)
            layers[-1] = (layers[-1][0] * y_std, layers[-1][1] * y_std)
        return TrainedModel(
            kind=kind, features=cfg["features"], feature_names=list(cfg["feature_names"]), joints=list(cfg["joints"]),
            conditions=list(cfg["conditions"]), robot_name=cfg["robot"]["name"],
            robot_sha256=cfg["robot"]["model_sha256"], dataset_hash=cfg["dataset_hash"], config=cfg,
            x_mean=extra["x_mean"].astype(np.float64), x_std=extra["x_std"].astype(np.float64),
            layers=layers,
            mixing={k: v.astype(np.float64) for k, v in extra.items() if k.startswith("M_")}, path=root,
        )  # fmt: skip
    except (KeyError, OSError, ValueError, TypeError, SafetensorError, AttributeError, IndexError,
            RecursionError) as err:  # a damaged or hand-edited config.json / weights file  # fmt: skip
        first = (str(err).splitlines() or [""])[0]
        raise ModelError(f"cannot load model: {type(err).__name__}: {first}", path=root) from err
