"""The Python API re-exported by ``import rina_logs``: one call per pipeline stage, with the CLI's rules.

Each function takes Runs or paths, returns the stage's result and writes only where it is given a path.
Heavy dependencies (Pinocchio, torch, MuJoCo, rerun) are imported inside the function that needs them, so
``import rina_logs`` and the Run I/O stay light. The CLI commands call these functions; errors are the
library's typed :class:`~rina_logs.errors.RinaLogsError` and say what is wrong, not which flag fixes it.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rina_logs.errors import ConfigError, RinaLogsError, RinaLogsWarning
from rina_logs.run import Run, read_run, write_run

if TYPE_CHECKING:
    from rina_logs.datasets import Dataset
    from rina_logs.diagnose.pipeline import DiagnoseConfig, RunDiagnosis
    from rina_logs.estimation.config import EstimateConfig
    from rina_logs.importers.topicmap import TopicMap
    from rina_logs.models.adaptation import AdaptationConfig
    from rina_logs.models.checkpoint import TrainedModel
    from rina_logs.models.train import TrainConfig, TrainResult
    from rina_logs.replay.compare import TrialResult
    from rina_logs.replay.open_loop import OpenLoopResult
    from rina_logs.robots.model import RobotModel

PathLike = str | Path
Location = Path | str  # rina_logs.storage.Location: a str is an fsspec URL
RunLike = Run | str | Path
DEFAULT_PRESET = "ros2-standard"

__all__ = [
    "build_dataset",
    "collect_log_locations",
    "collect_logs",
    "compare",
    "diagnose",
    "estimate",
    "import_log",
    "import_logs",
    "load_model",
    "read_run",
    "replay",
    "train",
    "view",
    "write_run",
]


def _as_run(run: RunLike) -> Run:
    return run if isinstance(run, Run) else read_run(run)


def _topic_map(preset: str | TopicMap | None, topic_map: PathLike | None) -> TopicMap:
    from rina_logs.importers.presets import get_preset
    from rina_logs.importers.topicmap import load_topic_map

    if topic_map is not None:
        if preset is not None:
            raise ConfigError("give a preset or a topic map, not both")
        return load_topic_map(Path(topic_map))
    if preset is None or isinstance(preset, str):
        return get_preset(preset or DEFAULT_PRESET)
    return preset


def _is_lcm(path: Path) -> bool:
    from rina_logs.importers.base import detect_importer

    try:
        return path.is_file() and detect_importer(path) == "lcm"
    except RinaLogsError:
        return False  # the import reports it with the log's own error


def import_log(
    path: PathLike,
    preset: str | TopicMap | None = None,
    *,
    topic_map: PathLike | None = None,
    robot: PathLike | None = None,
    max_gap: int | None = None,
) -> Run:
    """Return the canonical Run of one log (a ROS 1 bag, ROS 2 bag folder or .db3/.mcap, MCAP, CSV or LCM file).

    ``preset`` names a topic preset (default ``ros2-standard``; ``cheetah-lcm`` for an LCM log) or is a TopicMap;
    ``topic_map`` is a TOML topic map file instead. ``robot`` is the model file recorded in the Run (default: the
    bundled Go1). Nothing is written: :func:`write_run` saves the Run.
    """
    from rina_logs.importers.pipeline import DEFAULT_MAX_GAP
    from rina_logs.importers.pipeline import import_log as _import
    from rina_logs.robots.model import load_robot

    tmap = _topic_map(preset, topic_map)
    if preset is None and topic_map is None and _is_lcm(Path(path)):
        tmap = _topic_map("cheetah-lcm", None)  # an LCM log cannot be ros2-standard: its own preset
    info = load_robot(robot).info()
    run: Run = _import(Path(path), tmap, robot=info, max_gap=DEFAULT_MAX_GAP if max_gap is None else max_gap)
    return run


def collect_logs(paths: Sequence[PathLike]) -> tuple[list[Path], list[str]]:
    """Return the logs named by ``paths`` (folders expanded) and one error line per path that names none."""
    logs, errors = collect_log_locations([Path(p) for p in paths])
    return [Path(p) for p in logs], errors


def collect_log_locations(places: Sequence[Location]) -> tuple[list[Location], list[str]]:
    """Return the logs at ``places`` (paths, or fsspec URLs as strings; folders expanded) and one error line per
    place that names none."""
    from rina_logs import storage
    from rina_logs.importers.base import LOG_SUFFIXES, orphan_storage

    def is_bag(folder: Location) -> bool:
        return storage.exists(storage.join(folder, "metadata.yaml"))

    logs: list[Location] = []
    errors: list[str] = []
    for place in places:
        if not storage.exists(place):
            errors.append(f"{place}: no such file or folder")
        elif storage.is_dir(place) and not is_bag(place):
            if isinstance(place, Path) and orphan_storage(place):
                logs.append(place)  # a bag folder that lost metadata.yaml: the importer reports it
                continue
            found = [
                c
                for c, folder in storage.entries(place)
                if (not folder and Path(storage.name_of(c)).suffix.lower() in LOG_SUFFIXES)
                or (not folder and storage.name_of(c).startswith("lcmlog"))  # lcm-logger's lcmlog-YYYY-MM-DD.NN
                or (folder and is_bag(c))
            ]
            if not found:
                errors.append(
                    f"{place}: folder holds no logs ({', '.join(LOG_SUFFIXES)} files or ROS 2 bag folders "
                    "with metadata.yaml)"
                )
            logs.extend(found)
        else:
            logs.append(place)
    return logs, errors


def import_logs(
    paths: PathLike | Sequence[PathLike], preset: str | TopicMap | None = None, **options: Any
) -> list[Run]:
    """Return the Runs of every log in ``paths`` (folders expanded, sorted), options as :func:`import_log`.

    A path that names no log is an error before anything is imported.
    """
    names = [paths] if isinstance(paths, str | Path) else list(paths)
    logs, errors = collect_logs(names)
    if errors:
        where, _, what = errors[0].partition(": ")
        raise ConfigError(what, path=where)
    return [import_log(log, preset, **options) for log in logs]


def estimate_with_notes(
    run: RunLike,
    *,
    robot: PathLike | RobotModel | None = None,
    config: EstimateConfig | None = None,
    kalman: str = "banded",
    alignment: str = "zoh",
    stance_prior: str = "auto",
    cache: dict[str, RobotModel] | None = None,
) -> tuple[Run, list[str]]:
    """Return the estimated + residual Run and the notes of what could not be done (see :func:`estimate`)."""
    from rina_logs.dynamics_stage import dynamics_run
    from rina_logs.estimation.config import EstimateConfig
    from rina_logs.estimation.pipeline import estimate_run
    from rina_logs.robots.model import RobotModel, robot_for

    src = _as_run(run)
    model = robot if isinstance(robot, RobotModel) else robot_for(src, robot, cache)
    estimated = estimate_run(src, model, config or EstimateConfig(), kalman=kalman)
    result, notes = dynamics_run(estimated, model, alignment=alignment, stance_prior=stance_prior)
    return result, list(notes)


def estimate(
    run: RunLike,
    *,
    robot: PathLike | RobotModel | None = None,
    config: EstimateConfig | None = None,
    kalman: str = "banded",
    alignment: str = "zoh",
    stance_prior: str = "auto",
) -> Run:
    """Return ``run`` with the estimated base state, contacts, q̈ and the inverse-dynamics residual columns.

    Both stages of ``rina-logs estimate``: the Kalman filter + RTS smoother, then Pinocchio inverse dynamics
    (``a_act``, ``res_*`` = y, ``rfree_*`` = r). The robot model is ``robot``, else the file the Run's
    metadata names, else the bundled Go1 (:func:`rina_logs.robots.model.robot_path_for`, the CLI's rule).
    What could not be done (e.g. no ``tau_cmd``: no residual) is a :class:`RinaLogsWarning`.
    """
    result, notes = estimate_with_notes(run, robot=robot, config=config, kalman=kalman, alignment=alignment,
                                        stance_prior=stance_prior)  # fmt: skip
    for note in notes:
        warnings.warn(note, RinaLogsWarning, stacklevel=2)
    return result


def build_dataset(runs: Sequence[RunLike], out: PathLike, *, overwrite: bool = False, **options: Any) -> Dataset:
    """Return the residual dataset of ``runs`` written into folder ``out`` (split by time blocks, normalised).

    ``options`` are :class:`rina_logs.datasets.DatasetOptions` fields (features, val_fraction, block_s, gap_s,
    seed). Each payload label of the Runs is one condition.
    """
    from rina_logs.datasets import DatasetOptions
    from rina_logs.datasets import build_dataset as _build

    return _build([_as_run(r) for r in runs], out, _options(DatasetOptions, options), overwrite=overwrite)


def _options(cls: Any, options: dict[str, Any], **fixed: Any) -> Any:
    """Return ``cls(**fixed, **options)`` with an unknown option as a ConfigError naming it."""
    import dataclasses

    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise ConfigError(f"unknown option(s) {', '.join(unknown)}; known: {', '.join(sorted(known - set(fixed)))}")
    return cls(**fixed, **options)


def train_to_folder(
    dataset: Dataset | PathLike, out: PathLike, config: TrainConfig, *, overwrite: bool = False
) -> tuple[TrainResult, Path]:
    """Return the training result of ``config`` on ``dataset`` and the checkpoint folder it was saved to."""
    from rina_logs.datasets import Dataset, load_dataset
    from rina_logs.models.checkpoint import save_model
    from rina_logs.models.train import train as _train

    ds = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
    target = Path(out)
    if target.exists() and any(target.iterdir()) and not overwrite:  # before training, not after
        from rina_logs.errors import OutputExists

        raise OutputExists("model folder exists and is not empty", path=target)
    result = _train(ds, config)
    return result, save_model(result, ds, target, overwrite=overwrite)


def train(
    dataset: Dataset | PathLike, out: PathLike, kind: str = "rina", *, overwrite: bool = False, **options: Any
) -> TrainedModel:
    """Return the model trained on ``dataset`` (Algorithm 1 for ``rina``, Eq. 1 for ``mlp``), saved in ``out``.

    ``options`` are :class:`rina_logs.models.train.TrainConfig` fields (steps, seed, batch, lr, ...).
    """
    from rina_logs.models.checkpoint import load_model as _load
    from rina_logs.models.train import TrainConfig

    _, path = train_to_folder(dataset, out, _options(TrainConfig, options, kind=kind), overwrite=overwrite)
    return _load(path)


def load_model(path: PathLike) -> TrainedModel:
    """Return the trained model in checkpoint folder ``path`` (safetensors weights; no pickle is loaded)."""
    from rina_logs.models.checkpoint import load_model as _load

    return _load(path)


def _models(models: Any) -> list[TrainedModel]:
    from rina_logs.models.checkpoint import TrainedModel

    items = [models] if isinstance(models, TrainedModel | str | Path) else list(models)
    return [m if isinstance(m, TrainedModel) else load_model(m) for m in items]


def _model_name(model: TrainedModel, index: int) -> str:
    return model.path.name if model.path is not None else f"model{index}"


def replay(
    models: TrainedModel | PathLike | Sequence[TrainedModel | PathLike],
    run: RunLike,
    *,
    laws: Sequence[str] = ("ls",),
    adaptation: AdaptationConfig | None = None,
    init_from_training: bool = False,
    include_zero: bool = True,
) -> dict[str, OpenLoopResult]:
    """Return the open-loop replay of each model over one residual Run, by method name (``zero``, ``rina:M``…).

    RINA models adapt M causally by Algorithm 2 under each law (``ls``, ``kalman``); each result holds ŷ,
    the metrics (``rmse``, ``share_removed``, per joint) and the parameters used.
    """
    from rina_logs.models.adaptation import AdaptationConfig
    from rina_logs.replay.open_loop import methods_for, replay_run

    named = [(_model_name(m, i), m) for i, m in enumerate(_models(models))]
    methods = methods_for(named, adaptation or AdaptationConfig(), laws, include_zero=include_zero,
                          init_from_training=init_from_training)  # fmt: skip
    return {res.method.name: res for res in replay_run(_as_run(run), methods)}


def compare(
    models: TrainedModel | PathLike | Sequence[TrainedModel | PathLike] = (),
    *,
    table: str = "indoor",
    methods: Sequence[str] = (),
    oracle: bool = False,
    laws: Sequence[str] = ("ls",),
    conditions: Sequence[str] | None = None,
    terrains: Sequence[str] | None = None,
    seeds: Sequence[int] = (0,),
    realism: str = "ideal",
    duration: float | None = None,
    adaptation: AdaptationConfig | None = None,
    feed: str | None = None,
    jobs: int = 1,
) -> list[TrialResult]:
    """Return one closed-loop twin trial per payload condition × method × terrain × seed (Tables I/II).

    The methods are the uncompensated controller, the oracle (``oracle=True``), each model (RINA under each
    law, or MLP) and any further compensator specs in ``methods`` (e.g. ``physics:params.json``).
    ``table`` picks the paper's conditions, terrains and command profile (``indoor`` or ``outdoor``).
    ``adaptation`` defaults to the closed loop's (``CLOSED_LOOP_ADAPTATION``, as ``rina-logs compare``);
    ``feed`` ("torque", "mpc") sets how every compensator's prediction reaches the robot (None: each one's own).
    """
    from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.compare import CONDITION_FIELD, TABLES, MethodSpec, plan_trials, run_trials

    if table not in TABLES:
        raise ConfigError(f"unknown table {table!r}; known: {', '.join(TABLES)}")
    config = adaptation or CLOSED_LOOP_ADAPTATION
    specs = ["none", *(["oracle"] if oracle else [])]
    for model in _models(models):
        if model.path is None:
            raise ConfigError("compare needs models saved in a folder (the twin loads them by path)")
        if model.kind == "mlp":
            specs.append(f"mlp:{model.path}")
        else:
            specs += [f"{'rina' if law == 'ls' else 'rina-kalman'}:{model.path}" for law in laws]
    default_conditions, default_terrains, profile = TABLES[table]
    conds = tuple(conditions or default_conditions)
    factories = compensator_factories()
    specs_ = [MethodSpec(s, factories) for s in [*specs, *methods]]
    for m in specs_:  # build once now so a bad spec or model fails before any simulation
        for cond in conds if CONDITION_FIELD in m.spec else conds[:1]:
            m.build(config, cond)
    trials = plan_trials(conds, tuple(terrains or default_terrains), specs_, list(seeds), profile=profile,
                         realism=realism, duration=duration, feed=feed)  # fmt: skip
    results: list[TrialResult] = run_trials(trials, config, jobs=jobs)
    return results


def diagnose(
    run: RunLike,
    *,
    robot: PathLike | RobotModel | None = None,
    effects: Sequence[str] | None = None,
    config: DiagnoseConfig | None = None,
) -> RunDiagnosis:
    """Return the diagnosis of one Run: the physical effects that explain its residual, fitted and judged.

    A raw log is imported with the default preset first. ``effects`` restricts the registry's candidates
    (``rina-logs diagnose --list-effects``); ``config`` sets everything else. The robot is chosen by the same
    rule as :func:`estimate`.
    """
    import dataclasses

    from rina_logs.diagnose.pipeline import DiagnoseConfig, diagnose_run
    from rina_logs.robots.model import RobotModel, robot_for

    src = load_for_diagnosis(run)
    cfg = config or DiagnoseConfig()
    if effects is not None:
        cfg = dataclasses.replace(cfg, effects=tuple(effects))
    model = robot if isinstance(robot, RobotModel) else robot_for(src, robot)
    return diagnose_run(src, model, cfg)


def load_for_diagnosis(run: RunLike) -> Run:
    """Return ``run`` as a Run: a Run as is, a ``.parquet`` path read, any other path imported (default preset)."""
    if isinstance(run, Run):
        return run
    path = Path(run)
    return read_run(path) if path.suffix == ".parquet" else import_log(path)


def view(
    runs: RunLike | Sequence[RunLike],
    save: PathLike | None = None,
    *,
    diagnosis: PathLike | None = None,
    names: Sequence[str] | None = None,
    robot: PathLike | None = None,
    overwrite: bool = False,
) -> Path | None:
    """Return the .rrd file written at ``save`` with the Runs' rerun timelines and 3D robot (None: streamed).

    Without ``save`` the recording is streamed to a local rerun viewer it starts.
    """
    from rina_logs.export.rerun_view import export_rrd, spawn_view
    from rina_logs.robots.model import load_robot

    items = [runs] if isinstance(runs, Run | str | Path) else list(runs)
    loaded = [_as_run(r) for r in items]
    if not loaded:
        raise ConfigError("no Runs to view")
    model = load_robot(robot)
    diag = None if diagnosis is None else Path(diagnosis)
    name_list = None if names is None else list(names)
    if save is None:
        spawn_view(loaded, diagnosis=diag, names=name_list, robot=model)
        return None
    out: Path = export_rrd(loaded, Path(save), diagnosis=diag, names=name_list, robot=model, overwrite=overwrite)
    return out
