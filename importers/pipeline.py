"""Import one log into a canonical Run: read, check topics, align onto the joint clock, derive, fill metadata."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from rina_logs.errors import ConfigError, MissingTopic
from rina_logs.importers.align import clean_stamps, find_gaps, quat_rotate, resample
from rina_logs.importers.base import Extracted, LogSummary, detect_importer, get_importer
from rina_logs.importers.topicmap import TopicMap
from rina_logs.run import (
    EffectInfo,
    GapInfo,
    JSONValue,
    PayloadInfo,
    RobotInfo,
    Run,
    RunMeta,
    SourceInfo,
    StageInfo,
    TopicStats,
    columns,
    make_run,
    sha256_file,
)

DEFAULT_MAX_GAP = 10  # samples of the topic's own period
DEFAULT_CONTACT_THRESHOLD_N = 1.0
PD_PARTS = ("tau_ff", "q_des", "dq_des", "kp", "kd")


def summarize_log(path: str | Path) -> LogSummary:
    """Return what a raw log holds (topics, types, counts, rates, duration)."""
    p = Path(path)
    return get_importer(detect_importer(p)).summarize(p)


def import_log(
    path: str | Path, tmap: TopicMap, *, robot: RobotInfo | None = None, max_gap: int = DEFAULT_MAX_GAP
) -> Run:
    """Return the canonical Run of the log at ``path`` read through ``tmap`` (not yet written)."""
    if max_gap < 0:
        raise ConfigError(f"max_gap must be >= 0 samples, got {max_gap}")
    p = Path(path)
    importer = get_importer(detect_importer(p))
    extracted = importer.extract(p, tmap)
    used = extracted.topic_map or tmap
    _check_topics(p, used, extracted, importer.summarize)
    return _assemble(p, used, extracted, robot or RobotInfo(), max_gap)


def _check_topics(path: Path, tmap: TopicMap, ex: Extracted, summarize: Any) -> None:
    for spec in tmap.topics:
        series = ex.series[spec.label]
        if len(series.t_ns):
            continue
        if spec.optional and spec.label != tmap.clock:
            continue
        skipped = next((t for t in ex.summary.topics if t.topic == spec.topic and t.skipped), None)
        if skipped is not None:
            raise MissingTopic(f"topic {spec.topic!r} cannot be decoded: {skipped.skipped}", path=path)
        listed = next((t for t in ex.summary.topics if t.topic == spec.topic), None)
        full = None
        if listed is None:  # readers list only what they read: ask for the whole log (error path only)
            full = summarize(path)
            listed = full.topic(spec.topic)
        if listed is not None:
            raise MissingTopic(f"topic {spec.topic!r} ({listed.msgtype}) has no messages", path=path)
        have = [f"{t.topic} ({t.msgtype})" for t in (full.topics if full is not None else [])]
        raise MissingTopic(
            f"log has no topic {spec.topic!r} (topic map {tmap.name!r} needs it for "
            f"{', '.join(spec.fields)}); the log has: {', '.join(have) or 'no topics'}",
            path=path,
        )


def _assemble(path: Path, tmap: TopicMap, ex: Extracted, robot: RobotInfo, max_gap: int) -> Run:
    clock_series = ex.series[tmap.clock]
    clock = clean_stamps(clock_series.topic, clock_series.t_ns)
    t = clock.t_ns
    values: dict[str, Any] = {}
    gaps: list[GapInfo] = list(find_gaps(clock_series.topic, clock, max_gap))
    stats: list[TopicStats] = [clock.stats]
    in_order = len(clock.rows) == len(clock_series.t_ns)  # no duplicates, so rows is 0..n-1 when sorted
    in_order = in_order and bool(np.all(clock.rows == np.arange(len(clock.rows))))
    for g, arr in clock_series.groups.items():
        values[g] = arr if in_order else arr[clock.rows]
    del ex.series[tmap.clock], clock_series  # free raw arrays as topics land on the clock: peak memory stays low
    for spec in tmap.topics:
        if spec.label == tmap.clock:
            continue
        series = ex.series.pop(spec.label)
        if not len(series.t_ns):
            continue
        clean = clean_stamps(series.topic, series.t_ns)
        topic_gaps = find_gaps(series.topic, clean, max_gap)
        gaps += topic_gaps
        stats.append(clean.stats)
        for g, arr in series.groups.items():
            values[g] = resample(clean, arr, t, spec.kind(g), topic_gaps)
        if spec.frame == "child" and "gt_linvel" in values and "gt_quat" in values:
            values["gt_linvel"] = quat_rotate(values["gt_quat"], values["gt_linvel"])
    if "tau_cmd" not in values and all(k in values for k in PD_PARTS):
        # a_ex as the motor applied it: tau + Kp (q_des - q) + Kd (dq_des - dq) (ARCHITECTURE.md)
        values["tau_cmd"] = (
            values["tau_ff"]
            + values["kp"] * (values["q_des"] - values["q"])
            + values["kd"] * (values["dq_des"] - values["dq"])
        )
    meta = _meta(path, tmap, ex, robot, max_gap, clock.period_ns, gaps, stats)
    threshold = _contact_threshold(ex.metadata)
    if ex.metadata is not None and "foot_force" in values and "gt_contact" not in values:
        force = values["foot_force"]
        values["gt_contact"] = np.where(np.isnan(force), np.nan, (force > threshold).astype(np.float64))
    cols: dict[str, Any] = {}
    for g, arr in values.items():
        names = columns(g, robot.joint_names) if g in _JOINT_GROUPS else columns(g)
        cols.update({c: arr[:, i] for i, c in enumerate(names)})  # views: the DataFrame makes the one copy
    return make_run(t, cols, meta).flag_nonfinite()


_JOINT_GROUPS = frozenset({"q", "dq", "ddq", "tau_meas", "tau_cmd", "tau_ff", "q_des", "dq_des", "kp", "kd",
                           "a_act", "res", "rfree", "yhat", "a_rina"})  # fmt: skip


def _contact_threshold(meta: dict[str, JSONValue] | None) -> float:
    value = (meta or {}).get("gt_contact_threshold_n", DEFAULT_CONTACT_THRESHOLD_N)
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"metadata gt_contact_threshold_n = {value!r} is not a number")
    return float(value)


def _payload(raw: JSONValue, path: Path) -> PayloadInfo:
    if raw is None:
        return PayloadInfo()
    if not isinstance(raw, dict) or "label" not in raw:
        raise ConfigError(f"metadata 'payload' = {raw!r} must be an object with label, mass_kg, offset_m", path=path)
    mass = raw.get("mass_kg")
    offset = raw.get("offset_m")
    if mass is not None and not isinstance(mass, (int, float)):
        raise ConfigError(f"metadata payload.mass_kg = {mass!r} is not a number", path=path)
    if offset is not None and (not isinstance(offset, list) or len(offset) != 3):
        raise ConfigError(f"metadata payload.offset_m = {offset!r} must be [x, y, z]", path=path)
    return PayloadInfo(
        label=str(raw["label"]),
        mass_kg=None if mass is None else float(mass),
        offset_m=None if offset is None else [float(v) for v in offset if isinstance(v, (int, float))],
    )


def _effects(raw: JSONValue, path: Path) -> list[EffectInfo]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise ConfigError(f"metadata 'effects' = {raw!r} must be a list of {{name, params}}", path=path)
    out = []
    for i, e in enumerate(raw):
        if not isinstance(e, dict) or not isinstance(e.get("name"), str):
            raise ConfigError(f"metadata effects[{i}] = {e!r} needs a string 'name'", path=path)
        name = e["name"]
        assert isinstance(name, str)
        params = e.get("params", {})
        out.append(EffectInfo(name=name, params=params if isinstance(params, dict) else {"value": params}))
    return out


def _meta(
    path: Path,
    tmap: TopicMap,
    ex: Extracted,
    robot: RobotInfo,
    max_gap: int,
    period_ns: float,
    gaps: list[GapInfo],
    stats: list[TopicStats],
) -> RunMeta:
    counts = {t.topic: t.count for t in ex.summary.topics}
    used = sorted({s.topic for s in tmap.topics if s.topic} | ({tmap.metadata_topic} & set(counts) - {None}))
    source = SourceInfo(
        path=str(path),
        sha256=_sha256(path),
        format=ex.summary.format,
        topics=used,
        message_counts={t: counts[t] for t in used if t in counts},
    )
    md = ex.metadata or {}
    notes = list(ex.notes)
    scenario = md.get("scenario")
    if scenario is not None:
        notes.append(f"scenario: {scenario}")  # the twin's tests read this repr
    terrain = md.get("terrain")
    return RunMeta(
        robot=dataclasses.replace(robot, joint_names=list(robot.joint_names)), sources=[source],
        topic_map=tmap.to_json(), payload=_payload(md.get("payload"), path),
        terrain=None if terrain is None else str(terrain),
        sample_rate_hz=round(1e9 / period_ns, 6) if np.isfinite(period_ns) and period_ns > 0 else 0.0,
        gaps=gaps, topic_stats=stats, effects=_effects(md.get("effects"), path), notes=notes,
        stages=[StageInfo("import", {"topic_map": tmap.name, "max_gap_samples": max_gap,
                                     "contact_threshold_n": _contact_threshold(ex.metadata),
                                     "format": ex.summary.format})],
    )  # fmt: skip


def _sha256(path: Path) -> str:
    """Return the sha256 of a file, or of a bag folder's files in name order."""
    if path.is_file():
        return sha256_file(path)
    import hashlib

    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(f.relative_to(path).as_posix().encode())
        h.update(bytes.fromhex(sha256_file(f)))
    return h.hexdigest()
