"""Import one log into a canonical Run: read, check topics, align onto the joint clock, derive, fill metadata.

Two ways, one result: ``import_log`` returns the Run in memory (library use, tests); ``import_to_file``
(``rina-logs import``) spills the extracted values to disk and aligns and writes the Run a window of
clock samples at a time, so its memory does not grow with the log, and writes the same file.
"""

from __future__ import annotations

import dataclasses
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rina_logs.errors import ConfigError, CorruptLog, MissingTopic
from rina_logs.files import clean_stale_temps, sha256_file, temp_prefix
from rina_logs.importers.assemble import AlignPlan, align_window, plan_alignment, window_columns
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
    RunWriter,
    SourceInfo,
    StageInfo,
    TopicStats,
    make_run,
)

NO_CMD_NOTE = "no commanded velocity"  # the note's start: commands that need cmd_* look for it
DEFAULT_MAX_GAP = 10  # samples of the topic's own period
DEFAULT_CONTACT_THRESHOLD_N = 1.0
WINDOW_ROWS = 4096  # clock samples aligned and written at a time by import_to_file (one Parquet row group)


def summarize_log(path: str | Path, *, lcm_types: list[str] | None = None) -> LogSummary:
    """Return what a raw log holds (topics, types, counts, rates, duration).

    ``lcm_types``: folders of extra ``.lcm`` type files an LCM log's channels are matched against (by fingerprint,
    besides the bundled ones); other formats ignore them.
    """
    p = Path(path)
    name = detect_importer(p)
    if name == "lcm" and lcm_types:
        from rina_logs.importers.lcm_reader import LcmLogReader

        return LcmLogReader().summarize(p, list(lcm_types))
    return get_importer(name).summarize(p)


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
    check_stamps(p, extracted, max_gap)
    return _assemble(p, used, extracted, robot or RobotInfo(), max_gap)


@dataclass
class Imported:
    """What ``import_to_file`` wrote: the Run file, its length and span, and its metadata."""

    path: Path
    samples: int
    duration_s: float
    meta: RunMeta


def import_to_file(
    path: str | Path,
    tmap: TopicMap,
    out: str | Path,
    *,
    robot: RobotInfo | None = None,
    max_gap: int = DEFAULT_MAX_GAP,
    overwrite: bool = False,
    window: int = WINDOW_ROWS,
    source: str | None = None,
) -> Imported:
    """Return what was written: the log's Run at ``out``, built with memory that does not grow with the log.

    The extracted values go to spill files in a temporary folder beside ``out`` (only the stamps, 8 bytes
    a message, stay in memory), and the Run is aligned and written ``window`` clock samples at a time, one
    Parquet row group each. The file reads back equal to ``write_run(import_log(path, tmap), out)``:
    the same values bit for bit and the same metadata. ``source``: the name the Run records as its source
    (a URL the log was copied from), default ``path``.
    """
    if max_gap < 0:
        raise ConfigError(f"max_gap must be >= 0 samples, got {max_gap}")
    if window < 1:
        raise ConfigError(f"window must be >= 1 samples, got {window}")
    p, target = Path(path), Path(out)
    robot = robot or RobotInfo()
    importer = get_importer(detect_importer(p))
    meta_template = RunMeta(robot=dataclasses.replace(robot, joint_names=list(robot.joint_names)))
    with RunWriter(target, meta_template, inputs=[p], overwrite=overwrite) as writer:
        target.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_temps(target)  # a killed import's spill folder goes now, not never
        with tempfile.TemporaryDirectory(prefix=temp_prefix(target, "spill-"), dir=target.parent) as spill:
            extracted = importer.extract(p, tmap, spill=Path(spill))
            used = extracted.topic_map or tmap
            _check_topics(p, used, extracted, importer.summarize)
            check_stamps(p, extracted, max_gap)
            plan, meta = _plan(p, used, extracted, robot, max_gap, source)
            writer.meta = meta
            for w0 in range(0, len(plan), window):
                w1 = min(len(plan), w0 + window)
                writer.write(plan.t_ns[w0:w1], window_columns(align_window(plan, w0, w1), robot.joint_names))
        t = plan.t_ns
        duration = float((t[-1] - t[0]).astype(np.float64) * 1e-9)
        return Imported(path=writer.close(), samples=len(t), duration_s=duration, meta=meta)


YEAR_2100_NS = 4_102_444_800 * 1_000_000_000  # 2100-01-01T00:00:00Z
SPIKE_MIN_NS = 1_000_000_000  # a stamp this far (and 1000 periods) from both neighbours is not a pause


def check_stamps(path: Path, ex: Extracted, max_gap: int) -> None:
    """Raise CorruptLog naming the topic, message and value of an absurd stamp (beyond 2100, or a lone spike).

    A spike is a stamp far from both of its neighbours (in arrival order) while those two lie within the gap
    rule of each other: one bad number, not a pause in the recording. Left in, it would stretch the Run
    over years of NaN-free nonsense; a real pause (both sides continue from the far stamp) is kept.
    """
    for series in ex.series.values():
        t = series.t_ns
        if not len(t):
            continue
        late = np.flatnonzero(t > YEAR_2100_NS)
        if late.size:
            i = int(late[0])
            raise CorruptLog(f"topic {series.topic or series.label!r}: stamp {int(t[i])} ns at message {i} is beyond "
                             "the year 2100", path=path)  # fmt: skip
        if len(t) < 3:
            continue
        steps = np.abs(np.diff(t).astype(np.float64))
        period = float(np.median(steps[steps > 0])) if np.any(steps > 0) else 0.0
        far = max(float(SPIKE_MIN_NS), 1000.0 * period)
        near = (max_gap + 1) * period
        big = steps > far
        # interior spike: far from both neighbours, neighbours near each other
        mid = np.flatnonzero(big[:-1] & big[1:] & (np.abs(t[2:] - t[:-2]).astype(np.float64) <= near)) + 1
        ends = [i for i, ok in ((0, big[0] and steps[0] > far * 1000), (len(t) - 1, big[-1] and steps[-1] > far * 1000))
                if ok]  # fmt: skip
        spikes = sorted({*mid.tolist(), *ends})
        if spikes:
            i = spikes[0]
            j = i - 1 if i > 0 else i + 1
            raise CorruptLog(
                f"topic {series.topic or series.label!r}: stamp {int(t[i])} ns at message {i} lies "
                f"{abs(int(t[i]) - int(t[j])) * 1e-9:.3g} s from its neighbours (period {period * 1e-9:.3g} s); "
                "refusing an absurd stamp",
                path=path,
            )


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


def _plan(
    path: Path, tmap: TopicMap, ex: Extracted, robot: RobotInfo, max_gap: int, source: str | None = None
) -> tuple[AlignPlan, RunMeta]:
    """Return the alignment plan and the Run's metadata (all but the non-finite counts, known once aligned)."""
    threshold = _contact_threshold(ex.metadata)
    plan = plan_alignment(tmap, ex, max_gap, threshold if ex.metadata is not None else None)
    plan.robot_model_path = robot.model_path
    meta = _meta(path, tmap, ex, robot, max_gap, plan.clock.period_ns, plan.gaps, plan.stats, source)
    return plan, meta


def _assemble(path: Path, tmap: TopicMap, ex: Extracted, robot: RobotInfo, max_gap: int) -> Run:
    plan, meta = _plan(path, tmap, ex, robot, max_gap)
    cols = window_columns(align_window(plan, 0, len(plan)), robot.joint_names)  # views: the DataFrame copies
    return make_run(plan.t_ns, cols, meta).flag_nonfinite()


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
    source_name: str | None = None,
) -> RunMeta:
    counts = {t.topic: t.count for t in ex.summary.topics}
    meta_topic = {tmap.metadata_topic} if tmap.metadata_topic in counts else set()
    used = sorted({s.topic for s in tmap.topics if s.topic} | meta_topic)
    source = SourceInfo(
        path=source_name or str(path),
        sha256=_sha256(path),
        format=ex.summary.format,
        topics=used,
        message_counts={t: counts[t] for t in used if t in counts},
    )
    md = ex.metadata or {}
    notes = list(ex.notes)
    for spec in tmap.topics:
        found = ex.series.get(spec.label)
        if "cmd" in spec.fields and (found is None or not len(found.t_ns)):
            notes.append(f"{NO_CMD_NOTE}: the log has no {spec.topic or spec.label!r} messages, so the Run has no "
                         "cmd_* columns and tracking metrics (b_ex vs actual velocity) are unavailable")  # fmt: skip
    scenario = md.get("scenario")
    if scenario is not None:
        notes.append(f"scenario: {scenario}")  # the twin's tests read this repr
    terrain = md.get("terrain")
    twin = md.get("twin_version")  # a log the twin wrote: which twin code recorded it
    return RunMeta(
        robot=dataclasses.replace(robot, joint_names=list(robot.joint_names)), sources=[source],
        topic_map=tmap.to_json(), payload=_payload(md.get("payload"), path),
        terrain=None if terrain is None else str(terrain),
        sample_rate_hz=round(1e9 / period_ns, 6) if np.isfinite(period_ns) and period_ns > 0 else 0.0,
        gaps=gaps, topic_stats=stats, effects=_effects(md.get("effects"), path), notes=notes,
        stages=[StageInfo("import", {"topic_map": tmap.name, "max_gap_samples": max_gap,
                                     "contact_threshold_n": _contact_threshold(ex.metadata),
                                     "format": ex.summary.format,
                                     **({"damaged_source": ex.damage} if ex.damage is not None else {}),
                                     **({"twin_version": twin} if isinstance(twin, str) else {})})],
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
