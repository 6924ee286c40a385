"""A finished PackingPlan (packing_msgs_py.plan) into a PlanPacking service response."""
from __future__ import annotations

from typing import Any

from packing_msgs.msg import SkippedObject
from packing_msgs.srv import PlanPacking
from packing_msgs_py.plan import PackingPlan

from packing_msgs_py import _checks
from packing_msgs_py.dicts import message_to_dict
from packing_msgs_py.errors import MessageValidationError
from packing_msgs_py.metrics import metrics_to_msg
from packing_msgs_py.placements import placement_to_msg


def plan_to_response(plan: PackingPlan,
                     response: PlanPacking.Response | None = None) -> PlanPacking.Response:
    """Fill `response` (a new one if None) with the plan's placements, metrics, unpacked and skipped objects.

    Any object with the PlanPacking response's fields will do (the Pack action's
    result has them too). success is false when the plan was interrupted (a
    node died, a cancel); the placements made until then are kept.
    """
    if plan.metrics is None:
        raise MessageValidationError(
            f"plan ({plan.method}, seed {plan.seed}) has no metrics; compute the episode "
            "metrics before turning it into a response")
    if response is None:
        response = PlanPacking.Response()
    response.placements = [placement_to_msg(placement) for placement in plan.placements]
    response.metrics = metrics_to_msg(plan.metrics)
    response.unpacked = [_checks.uint32(object_id, "unpacked object id")
                         for object_id in plan.unpacked]
    response.skipped = [skipped_to_msg(skip) for skip in plan.skipped]
    response.success = not plan.interrupted
    response.message = f"{plan.interrupted}; {_summary(plan)}" if plan.interrupted else _summary(plan)
    return response


def skipped_to_msg(skip: dict[str, Any]) -> SkippedObject:
    """A plan's skipped entry ({"object_id", "reason"} and maybe "name") as a SkippedObject."""
    return SkippedObject(object_id=int(skip.get("object_id", -1)), name=str(skip.get("name", "")),
                         reason=str(skip.get("reason", "unknown")))


def response_to_dict(response: Any, summarize_images: bool = True) -> dict[str, Any]:
    """A service response as nested dicts, ready for yaml.safe_dump; images summarised."""
    return message_to_dict(response, summarize_images=summarize_images)


def _summary(plan: PackingPlan) -> str:
    text = (f"{plan.method}: packed {plan.metrics.packed} of {plan.items} objects "
            f"({plan.set_name}, seed {plan.seed})")
    if plan.skipped:
        reasons = sorted({str(skip.get("reason", "unknown")) for skip in plan.skipped})
        text += f"; {len(plan.skipped)} skipped ({', '.join(reasons)})"
    return text
