"""Input features x_t for the residual models, built from a Run by a named spec.

Two specs are registered:

- ``paper``: x_t = [s_t, a_ex(t-1)] with s = [ṗ, Θ, Θ̇, q, q̇] (RINA paper, Sec. III-A), d = 45.
  ṗ is the base linear velocity rotated into the BASE frame (payload effects do not depend on heading).
  Θ is the unit gravity direction in the base frame (3 numbers), not roll/pitch/yaw: it is continuous (no
  ±π wrap of yaw), heading-free (yaw cannot change a torque residual on flat ground) and it is exactly the
  quantity a payload's weight acts along. Θ̇ is the base angular velocity in the base frame.
- ``qdq_tau``: the public RINA code's inputs q, q̇, tau_cmd(t), d = 36.

Where a Run offers several sources for one quantity the first present one is used, in this order
(recorded by :func:`feature_sources`): linear velocity est_linvel (smoothed), est_linvel_causal, gt_linvel;
orientation est_quat, imu_quat, gt_quat; angular velocity est_angvel, imu_gyro, gt_angvel.
a_ex(t-1) at the first row is a_ex(0): every Run row gets a feature row, so X aligns with the Run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rina_logs.errors import ConfigError, MissingField
from rina_logs.run import FloatArray, Run
from rina_logs.spatial import quat_to_matrix as quat_to_matrix  # re-exported: its old home

LINVEL_SOURCES: tuple[str, ...] = ("est_linvel", "est_linvel_causal", "gt_linvel")
QUAT_SOURCES: tuple[str, ...] = ("est_quat", "imu_quat", "gt_quat")
ANGVEL_SOURCES: tuple[str, ...] = ("est_angvel", "imu_gyro", "gt_angvel")


def _first_present(run: Run, sources: Sequence[str], what: str) -> str:
    for prefix in sources:
        if run.has(prefix):
            return prefix
    raise MissingField(f"feature needs {what}: the Run has none of the column groups {list(sources)}", path=run.path)


def _linvel_body(run: Run) -> FloatArray:
    rot = quat_to_matrix(run.array(_first_present(run, QUAT_SOURCES, "base orientation")))
    v_world = run.array(_first_present(run, LINVEL_SOURCES, "base linear velocity"))
    return np.asarray(np.einsum("nji,nj->ni", rot, v_world))


def _gravity_body(run: Run) -> FloatArray:
    rot = quat_to_matrix(run.array(_first_present(run, QUAT_SOURCES, "base orientation")))
    return -rot[:, 2, :]  # R^T (0, 0, -1): third row of R, negated


def _angvel_body(run: Run) -> FloatArray:
    return run.array(_first_present(run, ANGVEL_SOURCES, "base angular velocity"))


def _shift_one(a: FloatArray) -> FloatArray:
    """Return a delayed by one row, the first row repeated (a(t-1) with a(-1) := a(0))."""
    out = np.empty_like(a)
    out[1:] = a[:-1]
    out[:1] = a[:1]
    return out


def _paper(run: Run) -> FloatArray:
    return np.hstack(
        [_linvel_body(run), _gravity_body(run), _angvel_body(run), run.array("q"), run.array("dq"),
         _shift_one(run.array("tau_cmd"))]
    )  # fmt: skip


def _qdq_tau(run: Run) -> FloatArray:
    return np.hstack([run.array("q"), run.array("dq"), run.array("tau_cmd")])


def _paper_names(joints: Sequence[str]) -> list[str]:
    return (
        [f"linvel_b_{a}" for a in "xyz"] + [f"gravity_b_{a}" for a in "xyz"] + [f"angvel_b_{a}" for a in "xyz"]
        + [f"q_{j}" for j in joints] + [f"dq_{j}" for j in joints] + [f"tau_cmd_prev_{j}" for j in joints]
    )  # fmt: skip


def _qdq_tau_names(joints: Sequence[str]) -> list[str]:
    return [f"q_{j}" for j in joints] + [f"dq_{j}" for j in joints] + [f"tau_cmd_{j}" for j in joints]


@dataclass(frozen=True)
class FeatureSpec:
    """A named way of turning a Run into model inputs."""

    name: str
    description: str
    build: Callable[[Run], FloatArray]
    names: Callable[[Sequence[str]], list[str]]
    source_groups: tuple[tuple[str, ...], ...]  # alternatives per quantity, first present wins

    def dim(self, joints: Sequence[str]) -> int:
        """Return the feature dimension d for these joints."""
        return len(self.names(joints))


FEATURES: dict[str, FeatureSpec] = {
    "paper": FeatureSpec(
        "paper", "x = [base linvel (base frame), gravity dir (base frame), base angvel, q, dq, tau_cmd(t-1)]",
        _paper, _paper_names, (LINVEL_SOURCES, QUAT_SOURCES, ANGVEL_SOURCES, ("q",), ("dq",), ("tau_cmd",)),
    ),
    "qdq_tau": FeatureSpec(
        "qdq_tau", "x = [q, dq, tau_cmd(t)] (public RINA code)", _qdq_tau, _qdq_tau_names,
        (("q",), ("dq",), ("tau_cmd",)),
    ),
}  # fmt: skip


def feature_spec(name: str) -> FeatureSpec:
    """Return the registered feature spec ``name``; an unknown name is a ConfigError listing the known ones."""
    try:
        return FEATURES[name]
    except KeyError:
        raise ConfigError(f"unknown feature set {name!r}; known: {', '.join(sorted(FEATURES))}") from None


def feature_sources(run: Run, spec: str) -> list[str]:
    """Return the column group used for each quantity of ``spec`` in this Run."""
    return [_first_present(run, alts, "/".join(alts)) for alts in feature_spec(spec).source_groups]


def build_features(run: Run, spec: str) -> FloatArray:
    """Return the (N, d) feature matrix of ``run`` under the named spec (one row per Run row)."""
    fs = feature_spec(spec)
    x = fs.build(run)
    bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
    if bad.size:
        i = int(bad[0])
        col = fs.names(run.joints)[int(np.flatnonzero(~np.isfinite(x[i]))[0])]
        raise MissingField(f"feature {col!r} is not finite at row {i} ({bad.size} rows affected)", path=run.path)
    return x


def paper_features_one(
    linvel_body: FloatArray,
    gravity_body: FloatArray,
    angvel_body: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    tau_cmd_prev: FloatArray,
) -> FloatArray:
    """Return one ``paper`` feature vector (45,) from its parts (for closed-loop use at control rate)."""
    return np.concatenate([linvel_body, gravity_body, angvel_body, q, dq, tau_cmd_prev])  # fmt: skip
