"""Issue 4 §4 on twin ground truth: base velocity, contacts, y without and with payload, payload wrench in r."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rina_logs.dynamics_stage import dynamics_run, residual_base_wrench
from rina_logs.estimation.pipeline import estimate_run
from rina_logs.orientation import rotation_matrices
from rina_logs.robots.model import RobotModel, default_model_path, load_robot
from rina_logs.run import Run

from .conftest import SKIP_S

TwinRun = Callable[[str], Run]
_CACHE: dict[tuple[str, str], Run] = {}


def residuals(twin_run: TwinRun, name: str, robot: RobotModel) -> Run:
    """Return the estimated + residual Run of twin scenario ``name`` with ``robot`` (cached)."""
    key = (name, str(robot.path))
    if key not in _CACHE:
        _CACHE[key] = dynamics_run(estimate_run(twin_run(name), robot), robot)[0]
    return _CACHE[key]


def _keep(run: Run) -> np.ndarray:
    keep = run.t >= SKIP_S
    keep[-2:] = False  # the zero-order-hold alignment has no successor for the last sample
    return keep


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


# the realistic twin (noise, friction, delay) is a log of its own that no other test here uses (~30 s): the
# acceptance tier; the ideal-sensor cases hold the same bounds in make test
@pytest.mark.parametrize("name", ["mount", "10lb", pytest.param("realistic", marks=pytest.mark.acceptance)])
def test_base_velocity_and_contacts(twin_run: TwinRun, robot: RobotModel, name: str) -> None:
    out = residuals(twin_run, name, robot)
    keep = _keep(out)
    truth = out.array("gt_linvel")[keep]
    smoothed = _rmse(out.array("est_linvel")[keep], truth)
    causal = _rmse(out.array("est_linvel_causal")[keep], truth)
    print(f"{name}: base velocity RMSE smoothed {smoothed:.4f} m/s, causal {causal:.4f} m/s")
    assert smoothed <= 0.03
    assert causal <= 0.05
    est, gt = out.array("contact")[keep] > 0.5, out.array("gt_contact")[keep] > 0.5
    tp, fp, fn = np.sum(est & gt), np.sum(est & ~gt), np.sum(~est & gt)
    f1 = 2 * tp / (2 * tp + fp + fn)
    print(f"{name}: contact F1 {f1:.4f}")
    assert f1 >= 0.95


def _model_with_mount(folder: Path) -> Path:
    """Return go1.xml with the twin's always-on mounting plate fused to the trunk: the plant's own model."""
    from rina_logs.replay.twin.scenarios import PAYLOADS

    mass, com, inertia = PAYLOADS["mount"].combined(include_plates=False)
    text = re.sub(r"<!--.*?-->", "", default_model_path().read_text(), flags=re.S)  # MuJoCo allows "--" in comments
    tree = ET.ElementTree(ET.fromstring(text))
    trunk = next(b for b in tree.iter("body") if b.get("name") == "trunk")
    body = ET.SubElement(trunk, "body", name="mount", pos=" ".join(f"{c:.6f}" for c in com))
    ET.SubElement(body, "inertial", pos="0 0 0", mass=f"{mass:.6f}",
                  diaginertia=" ".join(f"{inertia[i, i]:.8f}" for i in range(3)))  # fmt: skip
    path = folder / "go1_with_mount.xml"
    tree.write(path)
    return path


def test_y_is_estimation_noise_only_when_the_model_matches_the_plant(
    twin_run: TwinRun, robot: RobotModel, tmp_path_factory: pytest.TempPathFactory
) -> None:
    plant_model = load_robot(_model_with_mount(tmp_path_factory.mktemp("model")))
    assert plant_model.total_mass == pytest.approx(robot.total_mass + 1.5)
    out = residuals(twin_run, "mount", plant_model)
    y = out.array("res")[_keep(out)]
    rms = np.sqrt(np.mean(y**2, axis=0))
    print("mount, model with mount: RMS y per joint", np.round(rms, 3))
    stage = out.meta.stage("dynamics")
    assert stage is not None and stage.params["stance_prior"] == "foot_force"
    assert np.all(rms <= 1.0), rms
    # without the foot sensors f̂ is the minimum-norm split: wrong whenever 3–4 feet are down (touchdown
    # overlaps, grazing swing feet), which only the calves' share of the load shows; away from switches the
    # same noise floor
    plain = dynamics_run(out, plant_model, stance_prior="none")[0]
    contact = out.array("contact") > 0.5
    switch = np.zeros(len(out), bool)
    for i in np.flatnonzero(np.any(np.diff(contact, axis=0), axis=1)):
        switch[max(0, i - 6) : i + 8] = True
    y_plain, keep = plain.array("res"), _keep(out)
    rms_plain = np.sqrt(np.mean(y_plain[keep] ** 2, axis=0))
    away = np.sqrt(np.mean(y_plain[keep & ~switch] ** 2, axis=0))
    print("mount, model with mount, minimum-norm f̂: RMS y", np.round(rms_plain, 3), "beyond ±6 samples of a contact "
          "switch", np.round(away, 3))  # fmt: skip
    assert np.all(away <= 1.0), away
    nominal = residuals(twin_run, "mount", robot).array("res")[_keep(out)]
    print("mount, nominal model: RMS y per joint", np.round(np.sqrt(np.mean(nominal**2, axis=0)), 3))


def test_ten_pounds_centred_shows_under_predicted_support_torque(twin_run: TwinRun, robot: RobotModel) -> None:
    out = residuals(twin_run, "10lb", robot)
    keep = _keep(out)
    y, a_ex = out.array("res")[keep], out.array("tau_cmd")[keep]
    rms = np.sqrt(np.mean(y**2, axis=0))
    print("10lb: RMS y", np.round(rms, 2), "mean y", np.round(y.mean(axis=0), 2), "mean a_ex",
          np.round(a_ex.mean(axis=0), 2))  # fmt: skip
    calves = [2, 5, 8, 11]
    # the calves carry the weight: the motors push harder than the nominal model needs (y = a_act − a_ex
    # opposite in sign to the support torque), and by clearly more than the 1 N·m noise bound
    assert np.all(rms[calves] > 2.0)
    assert np.all(np.sign(y[:, calves].mean(axis=0)) == -np.sign(a_ex[:, calves].mean(axis=0)))
    assert np.all(np.abs(y[:, calves].mean(axis=0)) > 1.5)


def test_payload_wrench_is_recovered_from_r(twin_run: TwinRun, robot: RobotModel) -> None:
    out = residuals(twin_run, "10lb", robot)
    payload = next(e for e in out.meta.effects if e.name == "payload").params
    mass = float(payload["mass"])  # type: ignore[arg-type]
    com = np.array([payload["x"], payload["y"], payload["z"]], dtype=float)
    rows, fitted = residual_base_wrench(out, robot)
    # analytic: m (g − a_c) and its moment c × m (g − a_c) about the base origin, base frame, from the
    # twin's ground-truth motion, averaged over each sample interval as the dynamics stage aligns it
    dt = float(np.median(np.diff(out.t)))
    vel, omega = out.array("gt_linvel"), out.array("gt_angvel")
    acc, omega_dot = np.gradient(vel, dt, axis=0), np.gradient(omega, dt, axis=0)
    rot = rotation_matrices(out.array("gt_quat"))
    a_c = np.einsum("nji,nj->ni", rot, acc) + np.cross(omega_dot, com) + np.cross(omega, np.cross(omega, com))
    g_b = np.einsum("nji,j->ni", rot, np.array([0.0, 0.0, -9.81]))
    force = mass * (g_b - a_c)
    wrench = np.hstack([force, np.cross(com, force)])
    wrench = 0.5 * (wrench + np.roll(wrench, -1, axis=0))
    keep = _keep(out)[rows]
    wrench = wrench[rows]
    # touchdown impacts last less than a sample and both sides see them differently: judge the wrench
    # (a) over 10 ms means, (b) sample by sample away from contact switches; report (c) raw per sample
    contact = out.array("contact")[rows]
    switch = np.zeros(len(rows), bool)
    for i in np.flatnonzero(np.any(np.diff(contact, axis=0) != 0, axis=1)):
        switch[max(0, i - 3) : i + 4] = True
    kernel = np.ones(5) / 5

    def mean10ms(x: np.ndarray) -> np.ndarray:
        return np.stack([np.convolve(c, kernel, mode="same") for c in x.T], axis=1)

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1)) / np.mean(np.sum(b**2, axis=1))))

    averaged = rel(mean10ms(fitted)[keep], mean10ms(wrench)[keep])
    steady = rel(fitted[keep & ~switch], wrench[keep & ~switch])
    raw = rel(fitted[keep], wrench[keep])
    fitted, wrench = fitted[keep], wrench[keep]
    mean_fz = fitted[:, 2].mean() / wrench[:, 2].mean() - 1
    raw_base = out.array("rfree_base")[rows][keep]
    print(
        f"10lb: payload wrench from r, relative RMS error: 10 ms means {averaged:.3f}, away from switches "
        f"{steady:.3f}, raw samples {raw:.3f}; mean fz error {mean_fz:+.3f}; mean fz analytic "
        f"{wrench[:, 2].mean():.1f} N, raw base rows of r {raw_base[:, 2].mean():.1f} N"
    )
    assert averaged <= 0.10
    assert steady <= 0.10
    assert abs(mean_fz) <= 0.05
    # the base rows of r alone are not the payload wrench (P shares the load with the stance legs)
    assert abs(raw_base[:, 2].mean()) < 0.2 * abs(wrench[:, 2].mean())
