"""A short trace of why a walk fell, from its per-tick arrays (no ROS, no PyBullet).

Where a Table I or terrains trial reports only "fell", this says what the robot stood on:

- the first unexpected contact (ground truth): the first touch of the unperceived obstacle, or of the
  terrain by a link other than a foot (a shank, a thigh, the trunk), whichever came first,
- at that tick and at the tick the fall was declared: which feet the plan calls stance and
  which the force sensors do (|F| above the sim's ``contact_threshold``), and the static
  stability margin there, i.e. the signed distance (m, > 0 inside) of the COM's ground
  projection to the support polygon of the feet the sensors call stance,
- the first disagreement between plan and sensors that lasts ``MISMATCH_TIME``: a planned
  stance foot that carries nothing (a late or missed touch-down, a foot that slid off), or a
  planned swing foot that is loaded (it struck something), searched from the first contact on
  (from ``LOOKBACK_TIME`` before the fall without a contact).

Stance strings list the feet in contract order (lf, lh, rf, rh): "S" stance, "-" not.
"""

from __future__ import annotations

import numpy as np

from ldog_common.geometry import signed_distance_to_hull
from ldog_tools.analysis.obstacle_contacts import first_contact, tick_at
from msg_defs import contract

MISMATCH_TIME = 0.05
"""s: a plan/sensor disagreement counts once it has lasted this long (5 host ticks at 100 Hz):
a touch-down a tick late is no event."""
LOOKBACK_TIME = 3.0
"""s before the fall searched for the first disagreement when the robot touched no obstacle."""
MM_PER_M = 1000.0


def stance_string(flags) -> str:
    return "".join("S" if f else "-" for f in flags)


def _state_at(k: int, plan_stance: np.ndarray, loaded: np.ndarray, feet: np.ndarray, com: np.ndarray) -> dict:
    margin = signed_distance_to_hull(com[k, :2], feet[k][loaded[k], :2])
    return {"t_index": int(k), "plan_stance": stance_string(plan_stance[k]), "sensed_stance": stance_string(loaded[k]),
            "margin_mm": round(MM_PER_M * margin, 1) if np.isfinite(margin) else None}


def first_mismatch(t: np.ndarray, plan_stance: np.ndarray, loaded: np.ndarray, k0: int) -> dict | None:
    """The first foot from tick ``k0`` on whose planned phase and sensed load disagree for
    ``MISMATCH_TIME`` in a row: {"t", "foot", "kind"}, or None."""
    differ = plan_stance != loaded
    run_start = np.full(plan_stance.shape[1], -1)
    for k in range(k0, len(t)):
        for i in range(plan_stance.shape[1]):
            if not differ[k, i]:
                run_start[i] = -1
                continue
            if run_start[i] < 0:
                run_start[i] = k
            if t[k] - t[run_start[i]] >= MISMATCH_TIME:
                k_first = int(run_start[i])
                kind = "planned stance, unloaded" if plan_stance[k_first, i] else "planned swing, loaded"
                return {"t": float(t[k_first]), "foot": contract.LEGS[i], "kind": kind}
    return None


def first_leg_contact(leg_contacts: list, plan, t: np.ndarray, plan_t: np.ndarray) -> dict | None:
    """{"t", "what"} of the first touch of the terrain by a link other than a foot (``leg_contacts``:
    (t, ((link, normal z), ...)) in time order), e.g. "lf shank on the terrain in swing"; None if none."""
    first = first_contact(leg_contacts, plan, t, plan_t)
    if first is None:
        return None
    what = f"{first.leg} {first.part}" if first.leg else first.part
    return {"t": first.t, "what": f"{what} on the terrain" + (f" in {first.phase}" if first.phase else "")}


def fall_trace(t: np.ndarray, plan_t: np.ndarray, plan, feet: np.ndarray, com: np.ndarray, forces: np.ndarray,
               contacts: list, contact_threshold: float, leg_contacts: list | None = None) -> dict:
    """The trace of a fallen walk (JSON-able); the fall is declared at the last tick of ``t``.

    ``plan_t`` (n,) the controller's plan time at each tick (``t`` less the plan's start and any
    wait), ``feet`` (n, 4, 3) foot positions and ``com`` (n, 3) in W, ``forces`` (n, 4, 3) the
    measured foot forces, ``contacts`` the obstacle contacts (``obstacle_contacts.first_contact``),
    ``leg_contacts`` those of other links than the feet with the terrain (``first_leg_contact``).
    """
    t = np.asarray(t, dtype=float)
    plan_t = np.asarray(plan_t, dtype=float)
    n = len(t)
    loaded = np.linalg.norm(np.asarray(forces, dtype=float).reshape(n, -1, 3), axis=2) > contact_threshold
    if plan is not None:
        plan_stance = np.asarray(plan.contacts_at(plan_t)[1], dtype=bool)
    else:
        plan_stance = np.ones_like(loaded)
    out: dict = {"declared_t": float(t[-1]), "at_fall": _state_at(n - 1, plan_stance, loaded, feet, com),
                 "first_contact": None, "at_first_contact": None}
    candidates = []
    if contacts:
        first = first_contact(contacts, plan, t, plan_t)
        candidates.append({"t": first.t, "what": f"{first.leg or 'trunk'} {first.label}"})
    leg_first = first_leg_contact(leg_contacts or [], plan, t, plan_t)
    if leg_first is not None:
        candidates.append(leg_first)
    if candidates:
        out["first_contact"] = min(candidates, key=lambda c: c["t"])
        k_contact = tick_at(t, out["first_contact"]["t"])
        out["at_first_contact"] = _state_at(k_contact, plan_stance, loaded, feet, com)
        k0 = k_contact
    else:
        k0 = int(np.searchsorted(t, t[-1] - LOOKBACK_TIME))
    out["first_mismatch"] = first_mismatch(t, plan_stance, loaded, k0)
    out["text"] = fall_trace_text(out)
    return out


def fall_trace_text(trace: dict) -> str:
    """One line, e.g. "contact 2.50 s: lf shank on its side in swing (plan SS-S, sensed SS-S, margin 12 mm);
    first mismatch 2.56 s rf planned stance, unloaded; fall 3.21 s (plan SSSS, sensed SS-S, margin -8 mm)"."""
    def state(s: dict) -> str:
        margin = "none (no foot loaded)" if s["margin_mm"] is None else f"{s['margin_mm']:g} mm"
        return f"plan {s['plan_stance']}, sensed {s['sensed_stance']}, margin {margin}"

    parts = []
    c = trace.get("first_contact")
    if c is not None:
        parts.append(f"contact {c['t']:.2f} s: {c['what']} ({state(trace['at_first_contact'])})")
    else:
        parts.append("no unexpected contact")
    m = trace.get("first_mismatch")
    parts.append(f"first mismatch {m['t']:.2f} s {m['foot']} {m['kind']}" if m else "no plan/sensor mismatch")
    parts.append(f"fall {trace['declared_t']:.2f} s ({state(trace['at_fall'])})")
    return "; ".join(parts)
