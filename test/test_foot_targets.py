"""Foot targets: stance anchoring gated by foot speed, lift-off offsets fading out smoothly."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_common.task_space import TaskTarget
from ldog_control.foot_targets import (
    ANCHOR_DROP,
    ANCHOR_MAX_SPEED,
    ANCHOR_MIN_FORCE,
    ANCHOR_RELEASE_HEIGHT,
    SPEED_WINDOW_TICKS,
    FootTargets,
    quintic_fade,
)

DT = 0.002
LOADED = 5.0 * ANCHOR_MIN_FORCE
FD_STEP = 1e-6
FD_TOL = 1e-5
SWING = (1.0, 1.4)
PLANNED = np.array([[0.1, 0.06, 0.01], [-0.1, 0.06, 0.01], [0.1, -0.06, 0.01], [-0.1, -0.06, 0.01]])


def _target(t: float, stance, feet=PLANNED, v=None, a=None) -> TaskTarget:
    z3, z43 = np.zeros(3), np.zeros((4, 3))
    return TaskTarget(t, np.array([0.0, 0.0, 0.16]), z3, z3, np.array([0.0, 0.0, 0.0, 1.0]), z3, z3,
                      np.array(feet, dtype=float), z43 if v is None else v, z43 if a is None else a,
                      np.array(stance, dtype=bool))


def _forces(loaded=(True, True, True, True)) -> np.ndarray:
    f = np.zeros((4, 3))
    f[:, 2] = np.where(loaded, LOADED, 0.0)
    return f


@pytest.mark.parametrize("s", [0.0, 0.2, 0.5, 0.77, 0.99])
def test_quintic_fade_derivatives_match_finite_differences(s):
    duration = 0.4
    w = lambda x: quintic_fade(x / duration, duration)  # noqa: E731
    t = s * duration + 2 * FD_STEP
    _, dw, ddw = w(t)
    fd1 = (w(t + FD_STEP)[0] - w(t - FD_STEP)[0]) / (2 * FD_STEP)
    fd2 = (w(t + FD_STEP)[0] - 2 * w(t)[0] + w(t - FD_STEP)[0]) / FD_STEP ** 2
    assert dw == pytest.approx(fd1, abs=FD_TOL)
    assert ddw == pytest.approx(fd2, rel=1e-3, abs=1e-2)


def test_quintic_fade_ends():
    assert quintic_fade(0.0, 0.4) == (1.0, 0.0, 0.0)
    assert quintic_fade(1.0, 0.4) == (0.0, 0.0, 0.0)


def test_a_still_loaded_foot_is_anchored_where_it_is():
    ft = FootTargets(4)
    actual = PLANNED + np.array([0.003, -0.002, 0.0])
    for k in range(3):
        out = ft.adapt(_target(k * DT, [1, 1, 1, 1]), actual, _forces(), k * DT, None)
    np.testing.assert_allclose(out.p_W_feet, actual)


def test_a_sliding_foot_keeps_its_anchor():
    """A loaded foot that slides faster than ANCHOR_MAX_SPEED is pulled back, not chased."""
    ft = FootTargets(4)
    feet = PLANNED.copy()
    for k in range(3):
        ft.adapt(_target(k * DT, [1, 1, 1, 1]), feet, _forces(), k * DT, None)
    anchor = feet[3].copy()
    slide = 5.0 * ANCHOR_MAX_SPEED * DT
    for k in range(3, 30):
        feet = feet.copy()
        feet[3, 0] += slide
        out = ft.adapt(_target(k * DT, [1, 1, 1, 1]), feet, _forces(), k * DT, None)
    np.testing.assert_allclose(out.p_W_feet[3], anchor)
    assert feet[3, 0] - anchor[0] == pytest.approx(27 * slide)


def _anchored_then_sliding(ft: FootTargets, offset) -> tuple[TaskTarget, np.ndarray, np.ndarray]:
    """lf anchored at ``offset`` from its planned foothold, then sliding back and down (fast, lightly
    loaded) until it is more than ANCHOR_DROP below its anchor: (last target, measured feet, anchor)."""
    feet = PLANNED.copy()
    feet[0] += offset
    for k in range(3):
        ft.adapt(_target(k * DT, [1, 1, 1, 1]), feet, _forces(), k * DT, None)
    anchor = feet[0].copy()
    for k in range(3, 12):
        feet = feet.copy()
        feet[0] += [-0.001, 0.0, -0.0015]
        out = ft.adapt(_target(k * DT, [1, 1, 1, 1]), feet, _forces(), k * DT, None)
    assert feet[0, 2] < anchor[2] - ANCHOR_DROP
    return out, feet, anchor


@pytest.mark.parametrize("follow", [False, True])
def test_a_foot_sliding_off_an_edge_drops_its_anchor_only_with_anchor_follow_down(follow):
    """A foot anchored on a box's edge 3 cm up that slides back and down off it: with ``anchor_follow_down``
    the target leaves the edge (planned x, y at the foot's own height, followed down); without, it stays."""
    ft = FootTargets(4, anchor_follow_down=follow)
    out, feet, anchor = _anchored_then_sliding(ft, [0.005, 0.0, 0.03])  # on the edge, 5 mm ahead of the plan
    if follow:
        np.testing.assert_allclose(out.p_W_feet[0, :2], PLANNED[0, :2])
        assert out.p_W_feet[0, 2] == pytest.approx(feet[0, 2])
        assert not ft.anchored[0]
    else:
        np.testing.assert_allclose(out.p_W_feet[0], anchor)
    np.testing.assert_allclose(out.p_W_feet[1:], PLANNED[1:])  # the other, still feet keep their anchors


@pytest.mark.parametrize("above", [0.0, 0.5 * ANCHOR_RELEASE_HEIGHT, 2.0 * ANCHOR_RELEASE_HEIGHT])
def test_only_a_foot_above_its_planned_foothold_is_followed_down(above):
    """A foot anchored ``above`` its planned foothold slides down an incline (back and down, as the
    edge test's): ``anchor_follow_down`` releases it only if it stood more than ANCHOR_RELEASE_HEIGHT up, on
    something the plan did not know; on its own planned ground the anchor holds it where it stood."""
    ft = FootTargets(4, anchor_follow_down=True)
    out, _, anchor = _anchored_then_sliding(ft, [0.0, 0.0, above])
    if above > ANCHOR_RELEASE_HEIGHT:
        assert not ft.anchored[0]
        np.testing.assert_allclose(out.p_W_feet[0, :2], PLANNED[0, :2])
    else:
        assert ft.anchored[0]
        np.testing.assert_allclose(out.p_W_feet[0], anchor)


@pytest.mark.parametrize("limit", [False, True])
def test_after_a_slip_the_anchor_catches_up_no_faster_than_a_still_foot(limit):
    """A foot that slipped 3 mm in one tick and stands still again is re-anchored where it now is: with
    ``anchor_rate_limit`` the target moves there at ANCHOR_MAX_SPEED (continuous joint references), without
    it in one step once the foot reads as still."""
    ft = FootTargets(4, anchor_rate_limit=limit)
    feet = PLANNED.copy()
    for k in range(3):
        ft.adapt(_target(k * DT, [1, 1, 1, 1]), feet, _forces(), k * DT, None)
    slip = np.array([-0.003, 0.0, 0.0])
    feet = feet.copy()
    feet[0] += slip
    targets = []
    ticks = SPEED_WINDOW_TICKS + round(np.linalg.norm(slip) / (ANCHOR_MAX_SPEED * DT)) + 5
    for k in range(3, 3 + ticks):
        targets.append(ft.adapt(_target(k * DT, [1, 1, 1, 1]), feet, _forces(), k * DT, None).p_W_feet[0])
    steps = np.linalg.norm(np.diff(targets, axis=0), axis=1)
    np.testing.assert_allclose(targets[-1], feet[0], atol=1e-12)  # re-anchored where the foot stands
    if limit:
        assert steps.max() <= ANCHOR_MAX_SPEED * DT * (1 + 1e-9)
    else:
        assert steps.max() == pytest.approx(np.linalg.norm(slip))


def test_an_unloaded_stance_foot_aims_at_its_planned_foothold():
    ft = FootTargets(4)
    hanging = PLANNED + np.array([0.0, 0.0, 0.02])
    for k in range(3):
        out = ft.adapt(_target(k * DT, [1, 1, 1, 1]), hanging, _forces((True, True, True, False)), k * DT, None)
    np.testing.assert_allclose(out.p_W_feet[3], PLANNED[3])
    np.testing.assert_allclose(out.p_W_feet[:3], hanging[:3])


def test_a_swing_starts_at_the_real_foot_and_lands_on_the_plan():
    """The lift-off offset is added in full on the first swing tick and is gone at touch-down,
    with the velocity of the blend consistent with its position (finite differences)."""
    ft = FootTargets(4)
    actual = PLANNED.copy()
    actual[0] += np.array([0.02, 0.01, 0.0])  # the lf foot crept 2.2 cm before its swing
    window = lambda i, t: SWING  # noqa: E731
    t = SWING[0] - 3 * DT
    for _ in range(3):
        ft.adapt(_target(t, [1, 1, 1, 1]), actual, _forces(), t, window)
        t += DT
    first = ft.adapt(_target(SWING[0], [0, 1, 1, 1]), actual, _forces((False, True, True, True)), SWING[0], window)
    np.testing.assert_allclose(first.p_W_feet[0], actual[0])
    positions, velocities = [], []
    times = np.arange(SWING[0] + DT, SWING[1], DT)
    for t in times:
        out = ft.adapt(_target(t, [0, 1, 1, 1]), actual, _forces((False, True, True, True)), t, window)
        positions.append(out.p_W_feet[0].copy())
        velocities.append(out.v_W_feet[0].copy())
    positions, velocities = np.array(positions), np.array(velocities)
    fd = np.gradient(positions, DT, axis=0)
    np.testing.assert_allclose(velocities[2:-2], fd[2:-2], atol=2e-3)
    np.testing.assert_allclose(positions[-1], PLANNED[0], atol=1e-6)
    assert np.abs(velocities).max() > 0.01  # the blend really moves the foot


def test_a_foot_landing_high_keeps_its_touch_down_height_even_while_moving():
    """A foot that lands on an unperceived box (2 cm above its planned foothold, still sinking)
    keeps the height where it stands instead of being driven down to the plan (its first loaded
    tick's, and lower only as far as the foot itself is measured lower), and aims at the planned
    foothold horizontally until it is still."""
    ft = FootTargets(4)
    feet = PLANNED.copy()
    feet[3, 2] += 0.02
    swing = [1, 1, 1, 0]
    unloaded = _forces((True, True, True, False))
    for k in range(3):  # lowering onto the box, fast (10 x ANCHOR_MAX_SPEED)
        feet = feet.copy()
        feet[3, 2] -= 10.0 * ANCHOR_MAX_SPEED * DT
        ft.adapt(_target(k * DT, swing), feet, unloaded, k * DT, lambda i, t: SWING)
    touch = feet.copy()
    touch[3] += [5.0 * ANCHOR_MAX_SPEED * DT, 0.0, -10.0 * ANCHOR_MAX_SPEED * DT]  # still moving
    out = ft.adapt(_target(3 * DT, [1, 1, 1, 1]), touch, _forces(), 3 * DT, None)
    np.testing.assert_allclose(out.p_W_feet[3], [*PLANNED[3, :2], touch[3, 2]])
    sliding = touch.copy()
    sliding[3] += [5.0 * ANCHOR_MAX_SPEED * DT, 0.0, -0.001]
    out = ft.adapt(_target(4 * DT, [1, 1, 1, 1]), sliding, _forces(), 4 * DT, None)
    np.testing.assert_allclose(out.p_W_feet[3], [*PLANNED[3, :2], sliding[3, 2]])  # followed 1 mm down
    assert sliding[3, 2] > PLANNED[3, 2] + 0.015  # still on the box, not sent to the plan's height
    for k in range(5, 5 + 12):  # comes to rest: anchored where it stands
        out = ft.adapt(_target(k * DT, [1, 1, 1, 1]), sliding, _forces(), k * DT, None)
    np.testing.assert_allclose(out.p_W_feet[3], sliding[3])


def _descending_swing(t: float, z: float, vz: float = -0.3) -> TaskTarget:
    """lf in the lowering part of its swing: planned at height ``z``, sinking at ``vz``."""
    feet, v, a = PLANNED.copy(), np.zeros((4, 3)), np.zeros((4, 3))
    feet[0, 2], v[0, 2], a[0, 2] = z, vz, 2.0
    return _target(t, [0, 1, 1, 1], feet, v, a)


def _window(_i: int, _t: float) -> tuple[float, float]:
    """A swing window without a lift-off offset to blend."""
    return 0.0, 10.0


def _lf_held_at(ft: FootTargets, above: float) -> tuple[np.ndarray, np.ndarray]:
    """All four feet standing, then lf measured ``above`` its planned foothold with no force on it:
    (measured feet, foot forces) for the ticks of its swing."""
    ft.adapt(_target(-DT, [1, 1, 1, 1]), PLANNED, _forces(), -DT, _window)
    feet = PLANNED.copy()
    feet[0, 2] += above
    return feet, _forces((False, True, True, True))


def _swing_until_contact(ft: FootTargets, contact_force, vz: float = -0.3):
    """Lower lf onto something 2 cm above its planned foothold; the target two ticks after contact."""
    feet, forces = _lf_held_at(ft, 0.02)
    box_top = feet[0, 2]
    forces[0] = contact_force
    out = None
    for k in range(3):
        out = ft.adapt(_descending_swing(k * DT, box_top - 0.004 * k, vz), feet, forces, k * DT, _window)
    return out, box_top


def test_an_early_touch_down_stops_the_swing_where_the_foot_stands():
    """A swing foot loaded from below on its way down (an unperceived box) is held at that
    height, with no vertical velocity or acceleration left, instead of being driven 2 cm
    into the box; and its stance keeps that height."""
    ft = FootTargets(4)
    out, box_top = _swing_until_contact(ft, [0.5, 0.0, LOADED])
    assert out.p_W_feet[0, 2] == pytest.approx(box_top)
    assert out.v_W_feet[0, 2] == 0.0 and out.a_W_feet[0, 2] == 0.0
    np.testing.assert_allclose(out.p_W_feet[0, :2], PLANNED[0, :2])
    feet = PLANNED.copy()
    feet[0, 2] = box_top
    moving = feet + np.array([0.01, 0.0, 0.0])  # still moving: only the height is kept
    stance = ft.adapt(_target(3 * DT, [1, 1, 1, 1]), moving, _forces(), 3 * DT, None)
    assert stance.p_W_feet[0, 2] == pytest.approx(box_top)


@pytest.mark.parametrize("force, vz", [([2.0 * LOADED, 0.0, LOADED], -0.3),  # against a side: horizontal
                                       ([0.0, 0.0, LOADED], 0.0),  # at the apex, not on its way down
                                       ([0.0, 0.0, 0.5 * ANCHOR_MIN_FORCE], -0.3)])  # a touch, not a load
def test_a_swing_foot_follows_the_plan_unless_it_stands_on_something(force, vz):
    ft = FootTargets(4)
    out, box_top = _swing_until_contact(ft, force, vz)
    assert out.p_W_feet[0, 2] == pytest.approx(box_top - 0.008)
    assert out.v_W_feet[0, 2] == vz


def test_early_touch_down_can_be_switched_off():
    out, box_top = _swing_until_contact(FootTargets(4, early_touchdown=False), [0.0, 0.0, LOADED])
    assert out.p_W_feet[0, 2] == pytest.approx(box_top - 0.008)


@pytest.mark.parametrize("blocked", [True, False])
def test_a_swing_foot_held_up_by_its_leg_stops_descending_where_it_hangs(blocked):
    """A descending swing foot with no force on it that stays put while its target goes on down
    (its lower leg rests on a box's edge) is held where it hangs once the target is BLOCKED_GAP
    below it, and its stance keeps that height (unblocked, the unloaded stance foot is sent down to its
    planned foothold); a smaller lag is a free swing's and is followed;
    ``blocked_touchdown=False`` follows the plan down."""
    from ldog_control.foot_targets import BLOCKED_GAP

    ft = FootTargets(4, blocked_touchdown=blocked)
    feet, free = _lf_held_at(ft, 0.05)
    hang = feet[0, 2]
    drop = 0.004  # m per tick the target descends
    for k in range(8):
        z = hang - drop * k
        out = ft.adapt(_descending_swing(k * DT, z), feet, free, k * DT, _window)
        if hang - z <= BLOCKED_GAP or not blocked:
            assert out.p_W_feet[0, 2] == pytest.approx(z) and out.v_W_feet[0, 2] == -0.3
        else:
            assert out.p_W_feet[0, 2] == pytest.approx(hang)
            assert out.v_W_feet[0, 2] == 0.0 and out.a_W_feet[0, 2] == 0.0
    assert hang - z > BLOCKED_GAP  # the loop reached a blocked lag
    stance = ft.adapt(_target(8 * DT, [1, 1, 1, 1]), feet, free, 8 * DT, None)  # still no force on the foot
    assert stance.p_W_feet[0, 2] == pytest.approx(hang if blocked else PLANNED[0, 2])


def test_stumble_reflex_lifts_a_struck_swing_foot_backs_it_off_and_returns_it_to_the_plan():
    """``stumble=True``: lf swings forward at 0.2 m/s at 5 cm; pushed back (2 N, horizontal) it rises
    STUMBLE_LIFT while held STUMBLE_RETRACT behind where it was struck, then comes back onto its
    planned path; the reflex lasts three phases (the plan waits meanwhile, ``stumbling``)."""
    from ldog_control.foot_targets import STUMBLE_LIFT, STUMBLE_PHASE_TIME, STUMBLE_RETRACT

    ft = FootTargets(4, stumble=True)
    swing = [0, 1, 1, 1]
    v = np.zeros((4, 3))
    v[0, 0] = 0.2
    path = PLANNED.copy()
    path[0, 2] = 0.05
    ft.adapt(_target(1.0, [1, 1, 1, 1]), PLANNED, _forces(), 1.0, lambda i, t: SWING)
    ft.adapt(_target(1.0 + DT, swing, path, v), path, _forces((False, True, True, True)), 1.0 + DT,
             lambda i, t: SWING)
    struck = _forces((False, True, True, True))
    struck[0] = [-2.0, 0.0, 0.3]
    t0 = 1.1
    out = ft.adapt(_target(t0, swing, path, v), path, struck, t0, lambda i, t: SWING)
    assert ft.stumbling(0, t0) and out.p_W_feet[0, 0] == pytest.approx(path[0, 0] - STUMBLE_RETRACT)
    free = _forces((False, True, True, True))
    top = ft.adapt(_target(t0, swing, path, v), path, free, t0, lambda i, t: SWING, t0 + STUMBLE_PHASE_TIME)
    assert top.p_W_feet[0, 2] == pytest.approx(path[0, 2] + STUMBLE_LIFT)
    end = t0 + 3 * STUMBLE_PHASE_TIME
    back = ft.adapt(_target(t0, swing, path, v), path, free, t0, lambda i, t: SWING, end)
    np.testing.assert_allclose(back.p_W_feet[0], path[0], atol=1e-12)
    assert not ft.stumbling(0, end)
    assert not FootTargets(4).stumbling(0, t0)  # off by default (config/controller.yaml)
