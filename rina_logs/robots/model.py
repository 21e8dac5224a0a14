"""Load a robot model (MJCF or URDF) as a floating-base Pinocchio model with name maps."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.errors import ModelError, RobotModelMissing
from rina_logs.files import sha256_file
from rina_logs.run import JOINT_NAMES, LEGS, RobotInfo, model_joint_name

if TYPE_CHECKING:
    from rina_logs.run import Run


def default_model_path() -> Path:
    """Return the path of the bundled Go1 MJCF."""
    return Path(str(resources.files("rina_logs.robots.go1") / "go1.xml"))


@dataclass
class RobotModel:
    """A floating-base Pinocchio model plus the maps from our joint/leg names to its indices."""

    name: str
    path: Path
    sha256: str
    model: pin.Model
    joint_names: list[str]
    q_index: npt.NDArray[np.int64]  # position in pin's q of each joint, our order
    v_index: npt.NDArray[np.int64]  # position in pin's v of each joint, our order
    foot_frames: dict[str, int]
    total_mass: float

    def info(self) -> RobotInfo:
        """Return the metadata record describing this model."""
        return RobotInfo(
            name=self.name, model_path=str(self.path), model_sha256=self.sha256, joint_names=list(self.joint_names)
        )

    def new_data(self) -> pin.Data:
        """Return a fresh Pinocchio data object for this model."""
        return self.model.createData()

    def configuration(self, base_pos: npt.ArrayLike, base_quat_wxyz: npt.ArrayLike, q: npt.ArrayLike) -> np.ndarray:
        """Return Pinocchio's q from base position, base quaternion (w, x, y, z) and joints (our order)."""
        out: np.ndarray = np.array(pin.neutral(self.model), dtype=float)
        out[:3] = np.asarray(base_pos, dtype=float)
        w, x, y, z = np.asarray(base_quat_wxyz, dtype=float)
        out[3:7] = (x, y, z, w)  # Pinocchio stores quaternions (x, y, z, w)
        out[self.q_index] = np.asarray(q, dtype=float)
        return out

    def velocity(
        self, base_linvel_body: npt.ArrayLike, base_angvel_body: npt.ArrayLike, dq: npt.ArrayLike
    ) -> np.ndarray:
        """Return Pinocchio's v (base twist in the base frame, then joints in our order)."""
        out = np.zeros(self.model.nv)
        out[:3] = np.asarray(base_linvel_body, dtype=float)
        out[3:6] = np.asarray(base_angvel_body, dtype=float)
        out[self.v_index] = np.asarray(dq, dtype=float)
        return out


def load_robot(path: str | Path | None = None, *, joint_names: tuple[str, ...] = JOINT_NAMES) -> RobotModel:
    """Return the robot model at ``path`` (MJCF ``.xml`` or ``.urdf``), default Go1, with a free-flyer base."""
    p = default_model_path() if path is None else Path(path)
    if not p.is_file():
        raise ModelError("robot model file not found", path=p)
    try:
        if p.suffix.lower() == ".urdf":
            model = pin.buildModelFromUrdf(str(p), pin.JointModelFreeFlyer())
        elif p.suffix.lower() in {".xml", ".mjcf"}:
            model = pin.buildModelFromMJCF(str(p))
            if model.joints[1].shortname() != "JointModelFreeFlyer":
                model = pin.buildModelFromMJCF(str(p), pin.JointModelFreeFlyer(), "root")
        else:
            raise ModelError(f"unknown robot model extension {p.suffix!r}; use .xml (MJCF) or .urdf", path=p)
    except (RuntimeError, ValueError) as err:
        raise ModelError(f"Pinocchio could not load the model: {err}", path=p) from err
    names = list(model.names)
    q_index, v_index = [], []
    for j in joint_names:
        candidates = [n for n in (model_joint_name(j), j) if n in names]
        if not candidates:
            have = [n for n in names[2:]]
            raise ModelError(f"model has no joint {model_joint_name(j)!r}; it has {have}", path=p)
        jid = names.index(candidates[0])
        q_index.append(model.joints[jid].idx_q)
        v_index.append(model.joints[jid].idx_v)
    foot_frames: dict[str, int] = {}
    for leg in LEGS:
        fname = f"{leg}_foot"
        if not model.existFrame(fname):
            raise ModelError(f"model has no frame {fname!r} (a site or link at the foot contact point)", path=p)
        foot_frames[leg] = model.getFrameId(fname)
    mass = float(sum(inertia.mass for inertia in model.inertias))
    return RobotModel(
        name=p.stem,
        path=p,
        sha256=sha256_file(p),
        model=model,
        joint_names=list(joint_names),
        q_index=np.asarray(q_index, dtype=np.int64),
        v_index=np.asarray(v_index, dtype=np.int64),
        foot_frames=foot_frames,
        total_mass=mass,
    )


def robot_path_for(run: Run, override: str | Path | None = None) -> Path:
    """Return the robot model file for ``run``: ``override``, else the file its metadata names, else the Go1.

    The one rule every stage uses (``estimate``, ``diagnose``, the Python API). A Run that names another
    robot whose model file is not here is a :class:`RobotModelMissing` error rather than a silent Go1.
    """
    info = run.meta.robot
    if override is not None:
        return Path(override)
    if info.model_path and Path(info.model_path).is_file():
        return Path(info.model_path)
    if info.name in ("go1", default_model_path().stem):
        return default_model_path()
    raise RobotModelMissing(f"the Run names robot {info.name!r} whose model {info.model_path!r} is not here",
                            path=run.path)  # fmt: skip


def robot_for(run: Run, override: str | Path | None = None, cache: dict[str, RobotModel] | None = None) -> RobotModel:
    """Return the robot model for ``run`` (see :func:`robot_path_for`), its joints in the Run's order.

    ``cache`` (resolved path -> model) lets a batch load each model file once.
    """
    path = robot_path_for(run, override)
    key = f"{path.resolve()}|{','.join(run.joints)}"
    if cache is not None and key in cache:
        return cache[key]
    model = load_robot(path, joint_names=tuple(run.joints))
    if cache is not None:
        cache[key] = model
    return model
