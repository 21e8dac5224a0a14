"""What a twin run leaves behind: every signal as arrays, tracking metrics, and the ros2-standard log streams.

Kept apart from the loop (sim.py) so that readers of twin results need neither MuJoCo state nor the controller.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, cast

import numpy as np

from rina_logs.errors import ConfigError
from rina_logs.files import sha256_file
from rina_logs.replay.twin.presets import DEFAULT_PRESET, TwinPreset, get_preset
from rina_logs.replay.twin.scenarios import MOUNT_MASS, Scenario
from rina_logs.replay.twin.terrain import get_terrain
from rina_logs.replay.twin.writers import LogStreams, write_log
from rina_logs.run import JOINT_NAMES, JSONValue, model_joint_name
from rina_logs.spatial import quat_to_matrix

if TYPE_CHECKING:
    from rina_logs.replay.twin.controller import ControllerObs
    from rina_logs.replay.twin.plant import Plant

T0_NS = 1_700_000_000_000_000_000  # log clock at t = 0 (a fixed epoch keeps logs reproducible)
CMD_VEL_EVERY = 10  # /cmd_vel is written at 1/10 of the control rate (50 Hz), as a joystick driver would


@functools.cache
def _twin_code_digest() -> bytes:
    """Return the sha256 of the twin's code (replay/twin/*.py and the closed loop's recording, closed_loop.py)."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted([*here.glob("*.py"), here.parent / "closed_loop.py"]):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.digest()


@functools.cache
def twin_version(preset: str = DEFAULT_PRESET) -> str:
    """Return a short hash of the twin that records with preset ``preset``: its code and the preset's settings.

    Training data recorded in the twin carries it, so a model trained on data from another twin (other controller,
    probe or plant code, or another preset of the same code: ``legacy`` against ``go1``) can be told apart from one
    that matches the loop it is put in.
    """
    settings = json.dumps(get_preset(preset).as_dict(), sort_keys=True).encode()
    return hashlib.sha256(_twin_code_digest() + b"\0" + settings).hexdigest()[:12]


class TrackingRMSE(NamedTuple):
    """Tracking error of b_ex: linear = RMS of |(vx, vy) − cmd| (m/s), angular = RMS of wz − cmd (rad/s)."""

    linear: float
    angular: float


@dataclass
class TwinLog:
    """Arrays of one twin run on the control clock (500 Hz), measured, commanded and ground truth."""

    scenario: Scenario
    t: np.ndarray  # (N,) s
    b_ex: np.ndarray  # (N, 6) commanded base twist (vx, vy, vz, wx, wy, wz), base frame
    q: np.ndarray  # (N, 12) measured (encoder noise), Unitree order
    dq: np.ndarray
    tau_meas: np.ndarray  # (N, 12) torque the motors applied (after delay, scale, bias, limits; + sensing noise)
    tau_cmd: np.ndarray  # (N, 12) command sent to the motors: a_ex − ŷ
    a_ex: np.ndarray  # (N, 12) nominal controller output
    yhat: np.ndarray  # (N, 12) compensator output (zeros without one)
    imu_quat: np.ndarray  # (N, 4) measured orientation (w, x, y, z)
    imu_gyro: np.ndarray  # (N, 3) measured, base frame
    imu_acc: np.ndarray  # (N, 3) measured specific force, base frame
    gt_pos: np.ndarray  # (N, 3) world
    gt_quat: np.ndarray  # (N, 4)
    gt_linvel: np.ndarray  # (N, 3) world
    gt_angvel: np.ndarray  # (N, 3) base frame
    foot_force: np.ndarray  # (N, 4) normal contact force per foot, FR FL RR RL
    contact: np.ndarray  # (N, 4) bool, force > threshold
    contact_plan: np.ndarray  # (N, 4) bool, the controller's stance schedule
    fell: bool = False
    fell_at: float | None = None
    fall_reason: str | None = None  # what the fall detector saw, e.g. "trunk touches the ground"
    timing: dict[str, float] = field(default_factory=dict)  # seconds spent per part of the loop
    metadata: dict[str, JSONValue] = field(default_factory=dict)  # the /rina_logs/metadata record
    est_linvel: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (N, 3) the robot's estimate, world

    @classmethod
    def allocate(cls, scenario: Scenario, n: int) -> TwinLog:
        """Return a log with room for ``n`` samples."""
        z = np.zeros
        return cls(
            scenario,
            z(n),
            z((n, 6)),
            z((n, 12)),
            z((n, 12)),
            z((n, 12)),
            z((n, 12)),
            z((n, 12)),
            z((n, 12)),
            z((n, 4)),
            z((n, 3)),
            z((n, 3)),
            z((n, 3)),
            z((n, 4)),
            z((n, 3)),
            z((n, 3)),
            z((n, 4)),
            z((n, 4), dtype=bool),
            z((n, 4), dtype=bool),
            est_linvel=z((n, 3)),
        )

    def record_state(
        self,
        k: int,
        obs: ControllerObs,
        quat: np.ndarray,
        angvel: np.ndarray,
        acc: np.ndarray,
        linvel: np.ndarray | None = None,
    ) -> None:
        """Store sample k's measurements (``obs``), true orientation / angular velocity and true linear velocity.

        ``linvel``: the true world linear velocity when ``obs`` holds an estimate (None: ``obs``'s is the truth).
        """
        self.q[k], self.dq[k] = obs.q, obs.dq
        self.imu_quat[k], self.imu_gyro[k], self.imu_acc[k] = obs.base_quat_wxyz, obs.base_angvel_body, acc
        self.gt_pos[k], self.gt_quat[k], self.gt_angvel[k] = obs.base_pos, quat, angvel
        self.gt_linvel[k] = obs.base_linvel_world if linvel is None else linvel
        if len(self.est_linvel) > k:
            self.est_linvel[k] = obs.base_linvel_world

    def record_command(
        self, k: int, a_ex: np.ndarray, yhat: np.ndarray, command: np.ndarray, applied: np.ndarray, plan: np.ndarray
    ) -> None:
        """Store sample k's commands and the torque the motors applied."""
        self.a_ex[k], self.yhat[k], self.tau_cmd[k], self.tau_meas[k], self.contact_plan[k] = (
            a_ex,
            yhat,
            command,
            applied,
            plan,
        )

    def truncated(self, n: int) -> TwinLog:
        """Return the first ``n`` samples."""
        arrays = {
            f.name: getattr(self, f.name)[:n]
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), np.ndarray)
        }
        return dataclasses.replace(self, **arrays)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """Return the simulated time in seconds."""
        return float(len(self.t) * (self.t[1] - self.t[0])) if len(self.t) > 1 else 0.0

    def body_linvel(self) -> np.ndarray:
        """Return the true base linear velocity in the base frame (N, 3)."""
        out: np.ndarray = np.einsum("nji,nj->ni", quat_to_matrix(self.gt_quat), self.gt_linvel)
        return out

    def max_tilt(self, skip_s: float = 1.0) -> float:
        """Return the largest true |roll| or |pitch| (rad) after the first ``skip_s`` (NaN when nothing is left):
        how near the run came to the controller's safety stop or a fall."""
        keep = self.t > skip_s
        if not np.any(keep):
            return float("nan")
        rot = quat_to_matrix(self.gt_quat[keep])
        roll = np.arctan2(rot[:, 2, 1], rot[:, 2, 2])
        pitch = np.arcsin(np.clip(-rot[:, 2, 0], -1.0, 1.0))
        return float(max(np.max(np.abs(roll)), np.max(np.abs(pitch))))

    def tracking_rmse(self, skip_s: float = 1.0) -> TrackingRMSE:
        """Return RMSE of true body-frame (vx, vy) and yaw rate against b_ex, ignoring the first ``skip_s``."""
        keep = self.t >= skip_s
        if not np.any(keep):
            return TrackingRMSE(float("nan"), float("nan"))
        v = self.body_linvel()[keep]
        lin = np.sqrt(np.mean(np.sum((v[:, :2] - self.b_ex[keep, :2]) ** 2, axis=1)))
        ang = np.sqrt(np.mean((self.gt_angvel[keep, 2] - self.b_ex[keep, 5]) ** 2))
        return TrackingRMSE(float(lin), float(ang))

    def paper_rmse(self, skip_s: float = 1.0, reference: str = "truth") -> TrackingRMSE:
        """Return the paper's three-axis errors: RMS of |v − v_cmd| (x, y, z, world) and |ω − ω_cmd| (roll, pitch, yaw).

        That is sqrt(Σ_axis mean_t(err²)): the norm of :meth:`paper_axis_rmse`'s per-axis figures.
        """
        lin, ang = self.paper_axis_rmse(skip_s, reference)
        return TrackingRMSE(float(np.sqrt(np.sum(lin**2))), float(np.sqrt(np.sum(ang**2))))

    def paper_axis_rmse(self, skip_s: float = 1.0, reference: str = "truth") -> tuple[np.ndarray, np.ndarray]:
        """Return the per-axis RMS errors (x, y, z world; roll, pitch, yaw rates) behind :meth:`paper_rmse`.

        The command (vx, vy, wz, base frame) is turned into the world frame with the heading it is compared in.
        ``reference="truth"``: the true velocity and heading; ``"estimate"``: what the robot measured itself by (its
        velocity estimate and estimated heading, the gyro), as on a real robot. NaN when nothing is past ``skip_s``.
        """
        if reference not in ("truth", "estimate"):
            raise ConfigError(f"reference={reference!r} must be 'truth' or 'estimate'")
        keep = self.t >= skip_s
        if not np.any(keep):
            return np.full(3, np.nan), np.full(3, np.nan)
        use_est = reference == "estimate" and len(self.est_linvel) == len(self.t)
        quat = self.imu_quat if use_est else self.gt_quat
        vel = self.est_linvel if use_est else self.gt_linvel
        omega = self.imu_gyro if reference == "estimate" else self.gt_angvel
        rot = quat_to_matrix(quat[keep])
        cmd_world = rot[:, :, 0] * self.b_ex[keep, 0:1] + rot[:, :, 1] * self.b_ex[keep, 1:2]
        lin = np.sqrt(np.mean((vel[keep] - cmd_world) ** 2, axis=0))
        ang = np.sqrt(np.mean((omega[keep] - self.b_ex[keep, 3:6]) ** 2, axis=0))
        return lin, ang

    def summary(self) -> str:
        """Return one line: scenario, duration, fell or not, tracking RMSE."""
        rmse = self.tracking_rmse()
        fell = f"FELL at {self.fell_at:.2f} s ({self.fall_reason})" if self.fell else "no fall"
        if not np.isfinite(rmse.linear):
            return f"{self.scenario.name}: {self.duration:.2f} s simulated, {fell}, tracking RMSE n/a (under 1 s)"
        return (
            f"{self.scenario.name}: {self.duration:.2f} s simulated, {fell}, tracking RMSE linear "
            f"{rmse.linear:.3f} m/s, angular {rmse.angular:.3f} rad/s"
        )

    def streams(self, rate_hz: float | None = None) -> LogStreams:
        """Return the ros2-standard log streams (joint topics at ``rate_hz``, default the control rate)."""
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.002
        if rate_hz is not None and not (np.isfinite(rate_hz) and 0 < rate_hz <= 1.0 / dt + 1e-9):
            raise ConfigError(f"log rate {rate_hz!r} Hz must be in (0, {1.0 / dt:g}] (the control rate)")
        every = 1 if rate_hz is None else max(1, int(1.0 / (dt * rate_hz) + 0.5))  # nearest divisor of 500 Hz
        sel = np.arange(0, len(self.t), every)
        stamps = T0_NS + np.round(self.t * 1e9).astype(np.int64)
        ts = stamps[sel]
        cmd_sel = sel[:: max(1, CMD_VEL_EVERY // every)]
        rot = quat_to_matrix(self.gt_quat[sel])
        return LogStreams(
            joint_names=[model_joint_name(j) for j in JOINT_NAMES],
            joint_t_ns=ts, q=self.q[sel], dq=self.dq[sel], tau_meas=self.tau_meas[sel],
            cmd_t_ns=ts, tau_cmd=self.tau_cmd[sel],
            imu_t_ns=ts, imu_quat_wxyz=self.imu_quat[sel], imu_gyro=self.imu_gyro[sel], imu_acc=self.imu_acc[sel],
            cmd_vel_t_ns=stamps[cmd_sel], cmd_lin=self.b_ex[cmd_sel, :3], cmd_ang=self.b_ex[cmd_sel, 3:],
            contacts_t_ns=ts, foot_forces=self.foot_force[sel],
            odom_t_ns=ts, odom_pos=self.gt_pos[sel], odom_quat_wxyz=self.gt_quat[sel],
            odom_linvel_body=np.einsum("nji,nj->ni", rot, self.gt_linvel[sel]), odom_angvel_body=self.gt_angvel[sel],
            metadata=dict(self.metadata),
        )  # fmt: skip

    def write(
        self, path: str | Path, *, fmt: str | None = None, overwrite: bool = False, rate_hz: float | None = None
    ) -> Path:
        """Write the log as .mcap / .db3 / .bag / .csv (by extension or ``fmt``) atomically; return the path."""
        written: Path = write_log(Path(path), self.streams(rate_hz), fmt=fmt, overwrite=overwrite)
        return written


def _payload_truth(scenario: Scenario) -> tuple[dict[str, JSONValue], dict[str, JSONValue]]:
    mass, com, inertia = scenario.payload_spec.combined()
    declared: dict[str, JSONValue] = {
        "label": scenario.payload,
        "mass_kg": round(float(mass), 6),
        "offset_m": [round(float(c), 6) for c in com],
    }
    params: dict[str, JSONValue] = {
        "label": scenario.payload, "mass": float(mass), "x": float(com[0]), "y": float(com[1]), "z": float(com[2]),
        "inertia": [float(inertia[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))],
        "mount_kg": MOUNT_MASS, "declared": scenario.declare_payload,
    }  # fmt: skip
    return declared, {"name": "payload", "params": params}


def _preset_truth(preset: TwinPreset) -> list[JSONValue]:
    """Return the ground-truth records of what the preset adds to every plant joint (friction, armature)."""
    out: list[JSONValue] = []
    source = f"twin preset {preset.name}"
    if preset.coulomb or preset.viscous:
        out.append({"name": "joint_friction", "params": {"joints": "*", "coulomb": preset.coulomb,
                    "viscous": preset.viscous, "declared": False, "source": source}})  # fmt: skip
    if any(preset.armature):
        hip, thigh, calf = (float(a) for a in preset.armature)
        # the twin's controller model knows it (as the real controller's does); the nominal model of the logs not
        out.append({"name": "joint_armature", "params": {"hip": hip, "thigh": thigh, "calf": calf,
                    "declared": False, "source": source}})  # fmt: skip
    return out


def twin_metadata(
    scenario: Scenario,
    plant: Plant,
    *,
    seed: int,
    duration: float,
    compensator: str | None,
    fell_at: float | None,
    contact_threshold: float,
    fall_reason: str | None = None,
    warnings: dict[str, int] | None = None,
) -> dict[str, JSONValue]:
    """Return the /rina_logs/metadata record: declared payload (if declared), terrain, effects (ground truth)..."""
    declared, payload_effect = _payload_truth(scenario)
    effects: list[JSONValue] = [payload_effect, *(e.to_json() for e in scenario.all_effects())]
    effects += _preset_truth(get_preset(scenario.twin))
    meta: dict[str, JSONValue] = {
        "terrain": scenario.terrain,
        "terrain_params": cast("JSONValue", get_terrain(scenario.terrain).to_json()),
        "effects": effects,
        "scenario": {
            "name": scenario.name, "payload": scenario.payload, "terrain": scenario.terrain,
            "profile": scenario.profile, "realism": scenario.realism, "seed": seed, "duration_s": duration,
            "plant": plant.path.name, "plant_sha256": sha256_file(plant.path), "compensator": compensator,
            "declare_payload": scenario.declare_payload,
            "payload_events": [{"t": e.t, "action": e.action} for e in scenario.payload_events],
            "noise": cast("JSONValue", scenario.noise.to_json()),
            "twin": scenario.twin, "twin_preset": cast(JSONValue, get_preset(scenario.twin).as_dict()),
            "fell_at_s": fell_at, "fall_reason": fall_reason, "mujoco_warnings": dict(warnings or {}),
        },
        "gt_contact_threshold_n": contact_threshold,
        "twin_version": twin_version(scenario.twin),
    }  # fmt: skip
    if scenario.declare_payload:
        meta["payload"] = declared
    return meta
