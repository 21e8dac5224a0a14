"""Put extracted topics onto the joint-state clock one window of clock samples at a time.

``plan_alignment`` does everything that needs a whole topic at once, from its stamps alone: sorting
and de-duplicating them, counting duplicates, out-of-order and dropped messages, the median period
and the gaps. ``align_window`` then resamples every topic onto clock samples ``w0:w1`` and derives
``tau_cmd`` and ``gt_contact``, reading only the source rows that window needs (from memory, or from
the spill files of ``rina-logs import``). Because every decision uses the whole-topic stamps, the
windows joined give bit for bit what one window over the whole log gives, wherever the cuts fall:
an out-of-order message is sorted into place however late it arrives, and is counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rina_logs.importers.align import Fetch, clean_stamps, find_gaps, quat_rotate, resample_sorted
from rina_logs.importers.base import Extracted, FloatArray, GroupData, IntArray
from rina_logs.importers.topicmap import TopicMap, TopicSpec
from rina_logs.run import GapInfo, TopicStats, columns

PD_PARTS = ("tau_ff", "q_des", "dq_des", "kp", "kd")
JOINT_GROUPS = frozenset({"q", "dq", "ddq", "tau_meas", "tau_cmd", "tau_ff", "q_des", "dq_des", "kp", "kd",
                          "tau_cart", "a_act", "res", "rfree", "yhat", "a_rina"})  # fmt: skip


@dataclass
class TopicPlan:
    """One topic's clean stamps and where its values are (arrival order; ``rows`` maps clean -> arrival)."""

    spec: TopicSpec
    t_ns: IntArray  # strictly increasing
    rows: IntArray | None  # None when the topic arrived in order without duplicates (clean row i is row i)
    period_ns: float
    gaps: list[GapInfo]
    stats: TopicStats
    groups: dict[str, GroupData]


@dataclass
class AlignPlan:
    """What every window needs: the clock, each topic's plan, and the whole-log counts for the metadata."""

    t_ns: IntArray  # the Run's clock (the clock topic's clean stamps)
    clock: TopicPlan
    topics: list[TopicPlan]  # the other topics that have messages, in topic-map order
    gaps: list[GapInfo] = field(default_factory=list)
    stats: list[TopicStats] = field(default_factory=list)
    contact_threshold_n: float | None = None  # derive gt_contact from foot_force (logs that carry metadata)
    robot_model_path: str = ""  # the model whose foot Jacobians turn a commanded foot force into torque ("" Go1)

    def __len__(self) -> int:
        return len(self.t_ns)


def plan_alignment(tmap: TopicMap, ex: Extracted, max_gap: int, contact_threshold_n: float | None) -> AlignPlan:
    """Return the alignment plan; the raw stamps of ``ex.series`` are dropped as each topic is planned."""
    clock_spec = next(s for s in tmap.topics if s.label == tmap.clock)
    clock = _plan_topic(clock_spec, ex, max_gap)
    if clock is None:  # pipeline._check_topics reports a clock without messages before this
        raise ValueError(f"clock topic {clock_spec.topic!r} has no messages")
    plan = AlignPlan(t_ns=clock.t_ns, clock=clock, topics=[], contact_threshold_n=contact_threshold_n)
    plan.gaps += clock.gaps
    plan.stats.append(clock.stats)
    for spec in tmap.topics:
        if spec.label == tmap.clock:
            continue
        topic = _plan_topic(spec, ex, max_gap)
        if topic is not None:
            plan.topics.append(topic)
            plan.gaps += topic.gaps
            plan.stats.append(topic.stats)
    return plan


def _plan_topic(spec: TopicSpec, ex: Extracted, max_gap: int) -> TopicPlan | None:
    series = ex.series.pop(spec.label)
    n = len(series.t_ns)
    if not n:
        return None
    clean = clean_stamps(series.topic, series.t_ns)
    rows: IntArray | None = clean.rows
    if len(clean.rows) == n and clean.rows[0] == 0 and bool(np.all(np.diff(clean.rows) == 1)):
        rows = None  # in order, no duplicates: keep no index (8 bytes a sample less)
    return TopicPlan(spec=spec, t_ns=clean.t_ns, rows=rows, period_ns=clean.period_ns,
                     gaps=find_gaps(series.topic, clean, max_gap), stats=clean.stats,
                     groups=series.groups)  # fmt: skip


def _fetch(data: GroupData, rows: IntArray | None) -> Fetch:
    """Return the reader of clean rows lo:hi of one group (a slice when they lie in one run of arrival rows)."""

    def fetch(lo: int, hi: int) -> FloatArray:
        if rows is None:
            return data[lo:hi] if isinstance(data, np.ndarray) else data.rows(lo, hi)
        seg = rows[lo:hi]
        if len(seg) and int(seg[-1]) - int(seg[0]) == len(seg) - 1 and bool(np.all(np.diff(seg) == 1)):
            a, b = int(seg[0]), int(seg[-1]) + 1
            return data[a:b] if isinstance(data, np.ndarray) else data.rows(a, b)
        return data[seg] if isinstance(data, np.ndarray) else data.take(seg)

    return fetch


def align_window(plan: AlignPlan, w0: int, w1: int) -> dict[str, FloatArray]:
    """Return group -> (w1 - w0, k) values on clock samples ``w0:w1``, with tau_cmd and gt_contact derived."""
    t = plan.t_ns[w0:w1]
    values: dict[str, FloatArray] = {}
    clock = plan.clock
    for g, data in clock.groups.items():
        values[g] = _fetch(data, clock.rows)(w0, w1)
    for topic in plan.topics:
        spec = topic.spec
        for g, data in topic.groups.items():
            k = data.shape[1]
            values[g] = resample_sorted(topic.t_ns, topic.period_ns, _fetch(data, topic.rows), k, t, spec.kind(g),
                                        topic.gaps)  # fmt: skip
        if spec.frame == "child" and "gt_linvel" in values and "gt_quat" in values:
            values["gt_linvel"] = quat_rotate(values["gt_quat"], values["gt_linvel"])
    if "f_cart" in values and "q" in values and "tau_cart" not in values:
        from rina_logs.importers.lcm_cartesian import cartesian_torque  # Pinocchio only for cartesian commands

        values["tau_cart"] = cartesian_torque(plan.robot_model_path, values["q"], values["f_cart"])
    if "tau_cmd" not in values and all(k in values for k in PD_PARTS):
        # a_ex as the motor applied it: tau + Kp (q_des - q) + Kd (dq_des - dq) (ARCHITECTURE.md), plus J^T f
        # of a commanded foot force when the log has one (Cheetah-software leg commands)
        values["tau_cmd"] = (
            values["tau_ff"]
            + values["kp"] * (values["q_des"] - values["q"])
            + values["kd"] * (values["dq_des"] - values["dq"])
        )
        if "tau_cart" in values:
            values["tau_cmd"] = values["tau_cmd"] + values["tau_cart"]
    threshold = plan.contact_threshold_n
    if threshold is not None and "foot_force" in values and "gt_contact" not in values:
        force = values["foot_force"]
        values["gt_contact"] = np.where(np.isnan(force), np.nan, (force > threshold).astype(np.float64))
    return values


def window_columns(values: dict[str, FloatArray], joints: list[str]) -> dict[str, FloatArray]:
    """Return the Run columns (``q_FR_hip`` …) of one window's groups, as views of their arrays."""
    cols: dict[str, FloatArray] = {}
    for g, arr in values.items():
        names = columns(g, joints) if g in JOINT_GROUPS else columns(g)
        cols.update({c: arr[:, i] for i, c in enumerate(names)})
    return cols
