"""EpisodeMetrics (packing_msgs_py.plan) to and from packing_msgs/PackingMetrics."""
from __future__ import annotations

from packing_msgs.msg import PackingMetrics
from packing_msgs_py.plan import EpisodeMetrics

from packing_msgs_py import _checks


def metrics_to_msg(metrics: EpisodeMetrics) -> PackingMetrics:
    """The PackingMetrics message of an episode's metrics (latency in seconds per object)."""
    msg = PackingMetrics()
    msg.compactness = _checks.finite_float(metrics.compactness, "compactness")
    msg.pyramidality = _checks.finite_float(metrics.pyramidality, "pyramidality")
    msg.stability = _checks.finite_float(metrics.stability, "stability")
    msg.objective = _checks.finite_float(metrics.objective, "objective")
    msg.latency = _checks.non_negative_float(metrics.latency_s, "latency_s")
    msg.packed = _checks.uint32(metrics.packed, "packed")
    return msg


def msg_to_metrics(msg: PackingMetrics) -> EpisodeMetrics:
    """The EpisodeMetrics a PackingMetrics message holds."""
    return EpisodeMetrics(
        compactness=_checks.finite_float(msg.compactness, "compactness"),
        pyramidality=_checks.finite_float(msg.pyramidality, "pyramidality"),
        stability=_checks.finite_float(msg.stability, "stability"),
        packed=msg.packed,
        latency_s=_checks.non_negative_float(msg.latency, "latency"),
        objective=_checks.finite_float(msg.objective, "objective"),
    )
