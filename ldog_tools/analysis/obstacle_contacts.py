"""How a Table I trial met the unperceived obstacle: which link touched it first, on which
face, in which phase of that leg, and how long after that the robot fell (numbers where the
paper reports only pass/fail, to explain the failures).

Input: the simulator's ground-truth contacts with obstacles (``SimState.obstacle_contacts``,
or ``/ldog/obstacle_contacts`` in a bag; per tick: (robot link, z of the obstacle's surface normal)) and the plan, whose
``stance_at`` gives each leg's planned phase at the controller's plan time (recorded per tick: it
stands still while the controller waits for a late touch-down). No ROS, no PyBullet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from msg_defs import contract

FACE_NORMAL_TOLERANCE = 0.05
"""The obstacles are boxes with level tops: a contact normal with z within this of 1 is on the top
face, within this of 0 on a side face, anything between on an edge (a foot sphere on the top edge)."""
LINK_PARTS: dict[str, str] = {"foot": "foot", "lower_leg": "shank", "upper_leg": "thigh", "hip": "hip"}
"""Robot link name suffix (after ``<leg>_``) -> the part named in reports; any other link is the trunk."""
TRUNK = "trunk"
NO_CONTACT = "fell without touching it"


@dataclass(frozen=True)
class FirstContact:
    t: float
    """Sim time (s) of the first tick with a contact."""
    leg: str
    """Contract leg name, or "" for the trunk."""
    part: str
    face: str
    """"top", "edge" or "side" of the obstacle (``face_of``)."""
    phase: str
    """The leg's planned phase then: "swing" or "stance" ("" for the trunk)."""

    @property
    def label(self) -> str:
        """E.g. "shank on its side in swing" (the leg left out: the classes are summed over legs)."""
        return f"{self.part} on its {self.face}" + (f" in {self.phase}" if self.phase else "")


def link_part(link: str) -> tuple[str, str]:
    """(leg, part) of a robot link name, e.g. "lf_lower_leg" -> ("lf", "shank"); ("", "trunk") otherwise."""
    leg, _, rest = link.partition("_")
    if leg in contract.LEGS and rest in LINK_PARTS:
        return leg, LINK_PARTS[rest]
    return "", TRUNK


def face_of(normal_z: float) -> str:
    """"top", "side" or "edge" of a box obstacle from the z of its surface normal at the contact."""
    if normal_z >= 1.0 - FACE_NORMAL_TOLERANCE:
        return "top"
    return "side" if abs(normal_z) <= FACE_NORMAL_TOLERANCE else "edge"


def tick_at(t: np.ndarray, t_query: float) -> int:
    """Index of the first tick of ``t`` at or after ``t_query`` (the last one if none)."""
    return int(min(np.searchsorted(t, t_query), len(t) - 1))


def plan_time_at(t: np.ndarray, plan_t: np.ndarray, t_query: float) -> float:
    """The plan time at sim time ``t_query``, from the per-tick sim times ``t`` and plan times ``plan_t``."""
    k = tick_at(t, t_query)
    return float(plan_t[k] + (t_query - t[k]))


def first_contact(contacts: list[tuple[float, tuple[tuple[str, float], ...]]], plan, t: np.ndarray,
                  plan_t: np.ndarray) -> FirstContact | None:
    """The first tick's first contact (``contacts``: (t, ((link, normal z), ...)) in time order);
    the leg's phase from the plan at the plan time (``t``, ``plan_t`` per tick, ``plan_time_at``)."""
    if not contacts:
        return None
    t_contact, touching = contacts[0]
    link, normal_z = touching[0]
    leg, part = link_part(link)
    face = face_of(normal_z)
    phase = ""
    if leg:
        stance = plan.stance_at(plan_time_at(t, plan_t, t_contact)) if plan is not None else None
        phase = "stance" if stance is None or stance[contract.LEGS.index(leg)] else "swing"
    return FirstContact(float(t_contact), leg, part, face, phase)


def obstacle_numbers(contacts: list, plan, t: np.ndarray, plan_t: np.ndarray, fell: bool, t_end: float) -> dict:
    """The trial's obstacle figures (JSON-able): first contact, ticks in contact, the failure mode of a fall."""
    first = first_contact(contacts, plan, t, plan_t)
    out: dict = {"obstacle_contact_ticks": len(contacts),
                 "obstacle_first_contact": None if first is None else f"{first.leg or TRUNK} {first.label}",
                 "obstacle_first_contact_s": None if first is None else first.t,
                 "fall_after_contact_s": None, "failure_mode": None}
    if fell:
        out["failure_mode"] = NO_CONTACT if first is None else first.label
        if first is not None:
            out["fall_after_contact_s"] = float(t_end - first.t)
    return out
