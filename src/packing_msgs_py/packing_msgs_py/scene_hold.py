"""The ResetScene holder convention shared by the manager node (who holds) and sim_node (who checks).

A plan holds the sim node's scene under the holder "OWNER plan ID": a reset
by the same owner replaces its own hold (its next plan), anyone else is
refused while the hold lasts. No ROS imports.
"""
from __future__ import annotations

import uuid

PLAN_SEPARATOR = " plan "


def plan_holder(owner: str) -> str:
    """A fresh holder name for one plan of `owner`."""
    return f"{owner}{PLAN_SEPARATOR}{uuid.uuid4().hex[:8]}"


def holder_owner(holder: str) -> str:
    """The owner part of a holder name (the whole name when it names no plan)."""
    return holder.split(PLAN_SEPARATOR)[0]
