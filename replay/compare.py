"""Compensators compared the way the paper's Tables I and II do: payload conditions × methods (× terrains) × seeds.

Closed loop: every trial is one twin run (``replay.twin.sim.simulate``) with the method's compensator in the
loop; the metric is the RMSE between b_ex and the true base velocity (linear m/s over vx, vy; angular rad/s on
the yaw rate, ``TwinLog.tracking_rmse``), plus per-axis RMSE (x, y, z / roll, pitch, yaw, base frame) for the
radar plots. A trial whose robot fell is a failure: its RMSE covers the time before the fall and is marked †.
Trials are independent: they run through ``rina_logs.execution`` (in process, a local or an existing dask
cluster); with a ``store`` folder each trial's result is a JSON file there, so a rerun skips the finished ones.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rina_logs.errors import ConfigError
from rina_logs.models.adaptation import AdaptationConfig, FloatArray
from rina_logs.replay.twin.presets import DEFAULT_PRESET
from rina_logs.run import JSONValue
from rina_logs.storage import Location

if TYPE_CHECKING:
    from rina_logs.replay.twin.compensator import Compensator, Factories

INDOOR_CONDITIONS: tuple[str, ...] = (
    "0lb",
    "5lb",
    "10lb",
    "5lb-F",
    "7.5lb-F",
    "5lb-L",
    "7.5lb-L",
    "5lb-FL",
    "7.5lb-FL",
)
# Table II also has 7.5 lb centred; the twin's payload list has no such condition, so it is left out.
OUTDOOR_CONDITIONS: tuple[str, ...] = ("5lb", "5lb-F", "7.5lb-F", "5lb-L", "7.5lb-L")
OUTDOOR_TERRAINS: tuple[str, ...] = ("dirt", "gravel", "grass")
TABLES: dict[str, tuple[tuple[str, ...], tuple[str, ...], str]] = {
    "indoor": (INDOOR_CONDITIONS, ("concrete",), "indoor"),
    "outdoor": (OUTDOOR_CONDITIONS, OUTDOOR_TERRAINS, "outdoor"),
}
SKIP_S = 1.0  # settle time left out of every metric (the profiles stand for 0.5 s)
# The recovery metric's trailing window spans one trot cycle (~0.5 s): over 0.1 s the error swings with the
# gait phase by more than the 20 % tolerance, so it would never "settle" however fast M adapts.
DROP_WINDOW_S = 0.5
# "oracle": no compensator; the controller is given the true payload (replay.twin.oracle): what knowing the payload
# exactly does for this controller.
LABELS = {
    "none": "WBIC",
    "mlp": "MLP",
    "rina": "RINA",
    "rina-kalman": "RINA-Kalman",
    "rina-eq5": "RINA-Eq5",
    "oracle": "Oracle",
    "physics": "Physics",
}
CONDITION_FIELD = "{condition}"  # in a method spec: replaced by each trial's payload condition


@dataclass(frozen=True)
class MethodSpec:
    """A compensator spec as the twin names it: ``none``, ``mlp:MODEL``, ``rina:MODEL``, ``physics:JSON``…

    ``factories``: the compensators besides replay's own learned kinds (e.g. ``physics`` of the diagnosis), which
    the caller passes in (``rina_logs.plugins.compensator_factories()``); they take no part in equality.
    """

    spec: str
    factories: Factories = field(default_factory=dict, compare=False, repr=False)

    @property
    def kind(self) -> str:
        """Return the part before ':'."""
        return self.spec.partition(":")[0]

    @property
    def label(self) -> str:
        """Return the column label (WBIC, MLP, RINA, RINA-Kalman, or the spec)."""
        return LABELS.get(self.kind, self.spec)

    def for_condition(self, condition: str) -> str:
        """Return the spec with ``{condition}`` replaced by ``condition`` (one identified model per payload)."""
        return self.spec.replace(CONDITION_FIELD, condition)

    def build(self, config: AdaptationConfig, condition: str | None = None) -> Compensator | None:
        """Return a fresh compensator for a trial of ``condition`` (None for the uncompensated controller).

        A spec holding ``{condition}`` (e.g. ``physics:ids/{condition}/params.json``) needs the condition.
        """
        from rina_logs.replay.compensators import FACTORIES, KINDS, build_compensator
        from rina_logs.replay.twin.compensator import make_compensator

        spec = self.spec
        if CONDITION_FIELD in spec:
            if condition is None:
                raise ConfigError(f"method {spec!r} names {CONDITION_FIELD}: it needs a payload condition")
            spec = self.for_condition(condition)
        if self.kind in ("none", "oracle"):
            if spec.partition(":")[2]:
                raise ConfigError(f"method {self.kind!r} takes no argument, got {spec!r}")
            return None
        if self.kind in KINDS:
            return build_compensator(self.kind, spec.partition(":")[2] or None, config)
        return make_compensator(spec, {**FACTORIES, **self.factories})


@dataclass(frozen=True)
class Trial:
    """One closed-loop run: payload condition, terrain, method, seed."""

    condition: str
    terrain: str
    method: MethodSpec
    seed: int
    profile: str = "indoor"
    realism: str = "ideal"
    duration: float | None = None
    feed: str | None = None  # how every compensator's ŷ reaches the robot (twin.compensator.FEEDS); None: its own
    twin: str = DEFAULT_PRESET  # the twin preset: controller, plant and state estimate (twin.presets)


def with_feed(compensator: Compensator | None, feed: str | None) -> Compensator | None:
    """Return ``compensator`` set to reach the robot by ``feed`` ("torque", "mpc"; None: leave it as built)."""
    from rina_logs.replay.twin.compensator import FEEDS

    if feed is not None and feed not in FEEDS:
        raise ConfigError(f"feed {feed!r} is unknown; known: {', '.join(FEEDS)}", parameter="feed")
    if feed is None or compensator is None:
        return compensator
    setattr(compensator, "feed", feed)  # noqa: B010 - an attribute the Compensator protocol leaves optional
    return compensator


@dataclass
class TrialResult:
    """What one trial measured."""

    condition: str
    terrain: str
    method: str
    label: str
    seed: int
    linear: float
    angular: float
    linear_axes: list[float]  # x, y, z, base frame
    angular_axes: list[float]  # roll, pitch, yaw rate
    fell: bool
    fell_at: float | None
    sim_seconds: float
    wall_seconds: float
    residual_rmse: float | None = None  # rms of the loop's residual y = a_act − a_ex (N·m), the compensation error
    error: str | None = None
    extra: dict[str, JSONValue] = field(default_factory=dict)


def axis_rmse(
    t: FloatArray, b_ex: FloatArray, v_body: FloatArray, w_body: FloatArray
) -> tuple[list[float], list[float]]:
    """Return per-axis RMSE of base-frame linear (x, y, z) and angular (roll, pitch, yaw) velocity vs b_ex."""
    keep = t >= SKIP_S
    if not keep.any():
        return [math.nan] * 3, [math.nan] * 3
    lin = np.sqrt(np.mean((v_body[keep] - b_ex[keep, :3]) ** 2, axis=0))
    ang = np.sqrt(np.mean((w_body[keep] - b_ex[keep, 3:]) ** 2, axis=0))
    return [float(v) for v in lin], [float(v) for v in ang]


def run_trial(trial: Trial, config: AdaptationConfig) -> TrialResult:
    """Return the result of one twin run (errors inside the run are reported, not raised)."""
    from rina_logs.replay.closed_loop import RecordingCompensator
    from rina_logs.replay.twin.scenarios import Scenario
    from rina_logs.replay.twin.sim import simulate

    start = time.perf_counter()
    scenario = Scenario(
        f"{trial.condition}@{trial.terrain}",
        payload=trial.condition,
        terrain=trial.terrain,
        profile=trial.profile,
        realism=trial.realism,
        seed=trial.seed,
        twin=trial.twin,
    )
    rec = RecordingCompensator(
        inner=with_feed(trial.method.build(config, trial.condition), trial.feed),
        name=trial.method.spec,
        twin=scenario.twin,
    )
    controller = None
    if trial.method.kind == "oracle":
        from rina_logs.replay.twin.oracle import oracle_controller

        controller = oracle_controller(scenario)
    log = simulate(scenario, duration=trial.duration, compensator=rec, seed=trial.seed, controller=controller)
    rmse = log.tracking_rmse(skip_s=SKIP_S)
    lin_axes, ang_axes = axis_rmse(log.t, log.b_ex, log.body_linvel(), log.gt_angvel)
    y = np.array([r[1][-12:] for r in rec.rows[1:]])
    keep = np.array([r[0] for r in rec.rows[1:]]) >= SKIP_S
    # With ŷ applied, y = a_act − a_ex = p − ŷ already is the prediction error of the payload torque p
    # (subtracting ŷ again would count the compensation twice).
    residual = float(np.sqrt(np.nanmean(y[keep] ** 2))) if keep.any() else None
    truth, est = log.paper_rmse(SKIP_S, "truth"), log.paper_rmse(SKIP_S, "estimate")
    # the paper's three-axis figures (world-frame linear, roll/pitch/yaw rates) vs the truth and vs the robot's
    # own estimate; the twin preset says which controller, plant and estimate ran
    paper: dict[str, JSONValue] = {
        "paper_linear": truth.linear,
        "paper_angular": truth.angular,
        "paper_linear_est": est.linear,
        "paper_angular_est": est.angular,
        "twin": scenario.twin,
        # how near the trial came to failing (the preset's safety stop, a fall), and why it failed if it did
        "max_tilt": log.max_tilt(SKIP_S),
        "fall_reason": log.fall_reason,
    }
    return TrialResult(
        **_identity(trial),
        linear=rmse.linear,
        angular=rmse.angular,
        linear_axes=lin_axes,
        angular_axes=ang_axes,
        fell=bool(log.fell),
        fell_at=log.fell_at,
        sim_seconds=float(log.duration),
        wall_seconds=time.perf_counter() - start,
        residual_rmse=residual,
        extra=paper,
    )


def _identity(trial: Trial) -> dict[str, Any]:
    """Return the fields of a TrialResult that say which trial it is (the same for a result and a failure)."""
    return {"condition": trial.condition, "terrain": trial.terrain, "method": trial.method.spec,
            "label": trial.method.label, "seed": trial.seed}  # fmt: skip


def _safe_trial(args: tuple[Trial, AdaptationConfig]) -> TrialResult:
    trial, config = args
    try:
        return run_trial(trial, config)
    except Exception as err:
        return _failed(trial, f"{type(err).__name__}: {err}")


def _failed(trial: Trial, error: str) -> TrialResult:
    nan = math.nan
    return TrialResult(**_identity(trial), linear=nan, angular=nan, linear_axes=[nan] * 3, angular_axes=[nan] * 3,
                       fell=False, fell_at=None, sim_seconds=0.0, wall_seconds=0.0, error=error)  # fmt: skip


def trial_name(trial: Trial) -> str:
    """Return a file-safe name unique to the trial's condition, terrain, method, seed, profile and length."""
    method = re.sub(r"[^A-Za-z0-9.+-]+", "_", trial.method.spec).strip("_")
    length = "full" if trial.duration is None else f"{trial.duration:g}s"
    twin = "" if trial.twin == DEFAULT_PRESET else f"_{trial.twin}"  # the default's names stay as they were
    return f"{trial.terrain}_{trial.condition}_{method}_seed{trial.seed}_{trial.profile}_{trial.realism}_{length}{twin}"


def _spec_inputs(trial: Trial) -> tuple[Path, ...]:
    arg = trial.method.for_condition(trial.condition).partition(":")[2]
    return (Path(arg),) if arg and Path(arg).exists() else ()


def run_trial_to(trial: Trial, config: AdaptationConfig, target: Location | None) -> TrialResult:
    """Return the trial's result; a successful one is also written to ``target`` (JSON, atomically; a path or URL)."""
    from rina_logs import storage

    result = _safe_trial((trial, config))
    if target is not None and result.error is None:
        storage.write_bytes(target, json.dumps(asdict(result), sort_keys=True).encode())
    return result


def run_trials(
    trials: Sequence[Trial],
    config: AdaptationConfig,
    *,
    jobs: int | None = 1,
    scheduler: str | None = None,
    store: Location | None = None,
    desc: str = "compare",
) -> list[TrialResult]:
    """Return the results of all trials, in order, through the execution layer (``jobs`` workers or ``scheduler``).

    With ``store`` (a folder's path or URL), each finished trial is kept as ``store/<trial_name>.json`` with its
    inputs' hashes and parameters; a rerun with the same trials reads those back and runs only the rest.
    """
    from rina_logs import execution, storage
    from rina_logs._version import __version__

    tasks = []
    for trial in trials:
        target = None if store is None else storage.join(store, f"{trial_name(trial)}.json")
        params: dict[str, JSONValue] = {
            "trial": repr(trial),
            "adaptation": repr(config),
            "stage": "compare",
            "version": __version__,
        }
        tasks.append(execution.Task(trial_name(trial), run_trial_to, (trial, config, target), output=target,
                                    inputs=_spec_inputs(trial), params=params, force=True))  # fmt: skip
    batch = execution.run_tasks(tasks, jobs=jobs, scheduler=scheduler, desc=desc)
    execution.report(batch, verb="compare")
    out: list[TrialResult] = []
    for trial, task, outcome in zip(trials, tasks, batch.outcomes, strict=True):
        if outcome.skipped and task.output is not None:
            out.append(TrialResult(**json.loads(storage.read_bytes(task.output))))
        elif outcome.error is not None:  # the worker died RETRIES times: a failed trial, like one that raised
            out.append(_failed(trial, outcome.error))
        else:
            out.append(outcome.value)
    return out


def plan_trials(
    conditions: Sequence[str],
    terrains: Sequence[str],
    methods: Sequence[MethodSpec],
    seeds: Sequence[int],
    *,
    profile: str,
    realism: str = "ideal",
    duration: float | None = None,
    feed: str | None = None,
    twin: str = DEFAULT_PRESET,
) -> list[Trial]:
    """Return every (condition, terrain, method, seed) trial, validating names before any simulation."""
    from rina_logs.replay.twin.scenarios import Scenario

    for c in conditions:
        for terr in terrains:
            Scenario("check", payload=c, terrain=terr, profile=profile, realism=realism, twin=twin)
    if not methods or not seeds:
        raise ConfigError("compare needs at least one method and one seed")
    with_feed(None, feed)  # an unknown feed fails here, before any simulation
    return [
        Trial(c, terr, m, s, profile, realism, duration, feed, twin)
        for terr in terrains
        for c in conditions
        for m in methods
        for s in seeds
    ]


def results_json(results: Sequence[TrialResult]) -> list[JSONValue]:
    """Return the results as JSON-ready dicts."""
    return [asdict(r) for r in results]


def run_drop_trial(
    method: MethodSpec,
    config: AdaptationConfig,
    *,
    t_drop: float,
    duration: float,
    seed: int = 0,
    payload: str = "10lb",
    profile: str = "indoor",
    feed: str | None = None,
    twin: str = DEFAULT_PRESET,
) -> dict[str, JSONValue]:
    """Return how fast ``method``'s residual prediction recovers after the payload is dropped at ``t_drop``.

    The error is the residual prediction error e_t = p_t − ŷ_t, which in the loop is the measured y_t = a_act − a_ex
    itself, since the motors already applied a_ex − ŷ (N·m, rms over joints, trailing DROP_WINDOW_S);
    recovery is the time until it stays within 20 % of its steady state (the last 2 s of the run).
    """
    from rina_logs.replay.closed_loop import RecordingCompensator
    from rina_logs.replay.metrics import recovery_time
    from rina_logs.replay.twin.scenarios import PayloadEvent, Scenario
    from rina_logs.replay.twin.sim import simulate

    if not 0 < t_drop < duration - 2.5:
        raise ConfigError(
            f"a drop at {t_drop} s must leave > 2.5 s of the {duration} s run after it", parameter="drop_at"
        )
    scenario = Scenario(
        f"{payload}-drop@{t_drop:g}",
        payload=payload,
        profile=profile,
        seed=seed,
        payload_events=(PayloadEvent(t_drop, "drop"),),
        twin=twin,
    )
    inner = with_feed(method.build(config, payload), feed)
    rec = RecordingCompensator(inner=inner, name=method.spec, twin=scenario.twin)
    log = simulate(scenario, duration=duration, compensator=rec, seed=seed)
    if log.fell:
        return {"method": method.spec, "label": method.label, "fell_at": log.fell_at, "recovery_s": None}
    run = rec.to_run()
    t = run.t + float(rec.rows[0][0])
    err = run.array("res")
    out: dict[str, Any] = recovery_time(t, err, t_drop, window_s=DROP_WINDOW_S, tol=0.2, steady_s=2.0)
    before = (t > t_drop - 2.0) & (t < t_drop)
    out.update(
        method=method.spec,
        label=method.label,
        t_drop=t_drop,
        duration=duration,
        seed=seed,
        rmse_before_drop=float(np.sqrt(np.mean(err[before] ** 2))),
    )
    result: dict[str, JSONValue] = out
    return result
