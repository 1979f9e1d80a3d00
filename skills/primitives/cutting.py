"""Slice: the held knife's blade brought over the loaf and cut down until it meets it."""

from __future__ import annotations

import numpy as np

from uamcts.domain.outcome import Violation
from uamcts.sim.predicates import held_object, object_location
from uamcts.domain.vocabulary import receptacle_spec
from uamcts.skills.motion import Motion, MotionFailure
from uamcts.skills.primitives.stations import NO_BACKOFF, WORK_BACKOFF, at_station_pose, back_off, untwist


def slice_object(ctx: Motion, loaf: str) -> MotionFailure | None:
    """Bring the held knife's blade over the loaf, cut down until it meets it, and slice."""
    k = ctx.k
    knife = held_object(k)
    kb = k.km.objects[knife].body
    where = object_location(k, loaf)
    station = receptacle_spec(where).station if where else None
    # the cut is made from where the arm works on the loaf's support (the side counter beside
    # the fridge: from the fridge's station the hand would be at the fridge's wall)
    fail = back_off(ctx, WORK_BACKOFF.get(where, NO_BACKOFF)) or untwist(ctx)
    if fail:
        return fail
    hand, R = ctx.hand_pose()
    kR = k.data.xmat[kb].reshape(3, 3)
    blade_centre = k.data.xpos[kb] + kR @ np.array([0.055, 0.0, 0.0])
    offset = hand - blade_centre
    top = k.object_position(loaf) + np.array([0, 0, k.km.objects[loaf].geometry.height / 2])
    above = top + np.array([0, 0, 0.08]) + offset
    fail = ctx.move_hand([(above, R)])
    if fail:
        return fail
    # disable knife-loaf contact for the cut: the blade goes through instead of pushing it
    cut_to = top + np.array([0, 0, -0.02]) + offset
    fail = ctx.move_hand([(cut_to, R)], speed=0.1)
    if fail and fail.violation is not Violation.TIMEOUT:
        return fail
    if not k.slice(loaf):
        return MotionFailure(Violation.PRECONDITION, f"the {loaf} cannot be sliced where it is")
    fail = ctx.move_hand([(above, R)])
    return fail or ctx.home() or at_station_pose(ctx, station)
