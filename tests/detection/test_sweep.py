"""End-of-sweep detection: limits reached or passed, reversals, NUM_STEPS > 1, sectors through 0."""
from __future__ import annotations

import pytest

from auvplume.detection import SweepTracker


def back_and_forth(start, stop, step, passes, clamp, first=0):
    """Device angles of a head sweeping a sector ``passes`` times, and the sweep ends expected.

    ``clamp``: the head lands on each limit (as a driver that clips its last step); otherwise it
    turns at the last multiple of ``step`` inside the sector. A sweep ends on the first beam of a
    pass from which one more step would pass the far limit (the clipped beam at the limit, if
    any, then opens the next sweep).
    """
    length = (stop - start) % 400
    position, direction = first, 1
    positions, ends, pass_ended = [position], [], False
    while True:
        if not pass_ended and not 0 <= position + direction * step <= length:
            ends.append(len(positions) - 1)
            pass_ended = True
            if len(ends) == passes:
                break
        nxt = position + direction * step
        if not 0 <= nxt <= length:
            limit = length if direction > 0 else 0
            if clamp and position != limit:
                nxt = limit
            else:
                direction = -direction
                pass_ended = False
                continue
        position = nxt
        positions.append(position)
    angles = [(start + u) % 400 for u in positions]
    return angles, ends


@pytest.mark.parametrize("sector", [(150, 250), (350, 50), (300, 10), (0, 399)])
@pytest.mark.parametrize("step", [1, 3, 10])
@pytest.mark.parametrize("clamp", [True, False])
def test_back_and_forth_sweeps_end_at_each_turn(sector, step, clamp):
    angles, turn_indices = back_and_forth(*sector, step, passes=5, clamp=clamp)
    tracker = SweepTracker(*sector, num_steps=step)
    completed = []
    for i, angle in enumerate(angles):
        if tracker.update(angle):
            completed.append(i)
            assert tracker.last_sweep_full
            assert not tracker.turned
    assert completed == turn_indices


@pytest.mark.parametrize("step", [1, 3, 10])
def test_without_limits_sweeps_end_on_reversals(step):
    angles, turn_indices = back_and_forth(350, 50, step, passes=4, clamp=False, first=37)
    tracker = SweepTracker(num_steps=step)
    completed, full = [], []
    for i, angle in enumerate(angles):
        if tracker.update(angle):
            assert tracker.turned
            completed.append(i)
            full.append(tracker.last_sweep_full)
    # A reversal is seen one beam after the turn; the last pass never reverses.
    assert completed == [i + 1 for i in turn_indices[:-1]]
    assert full == [False, True, True]  # the first began mid-sector


def test_a_sweep_begun_mid_sector_is_not_full():
    tracker = SweepTracker(150, 250)
    done = [a for a in range(201, 251) if tracker.update(a)]
    assert done == [250] and not tracker.last_sweep_full
    done = [a for a in range(249, 149, -1) if tracker.update(a)]
    assert done == [150] and tracker.last_sweep_full


def test_passing_a_limit_ends_the_sweep_once():
    tracker = SweepTracker(150, 250, num_steps=3)
    angles = list(range(150, 250, 3)) + [252, 255, 252, 249]
    done = [a for a in angles if tracker.update(a)]
    assert done == [249]  # 249 + 3 would pass 250: the last beam of the sweep
    tracker = SweepTracker(150, 250, num_steps=4)
    done = [a for a in [238, 242, 246, 251, 253, 249, 245] if tracker.update(a)]
    assert done == [251]  # 246 + 4 lands on the limit, 251 has passed it
    # A head that overshoots past the limit (the sector is narrower than the scan) ends there.
    tracker = SweepTracker(350, 50)
    done = [a for a in [45, 48, 50, 52, 54, 53, 51] if tracker.update(a)]
    assert done == [50]
    tracker = SweepTracker(350, 50, num_steps=2)
    done = [a for a in [44, 47, 49, 52, 54, 52] if tracker.update(a)]
    assert done == [49]


def test_head_arriving_from_outside_the_sector():
    tracker = SweepTracker(150, 250)
    done = [a for a in list(range(140, 251)) + list(range(249, 100, -1)) if tracker.update(a)]
    assert done == [250, 150]
    assert tracker.last_sweep_full


def test_repeated_angles_are_ignored():
    tracker = SweepTracker(150, 250)
    angles = [248, 249, 250, 250, 250, 249, 249, 248]
    assert [a for a in angles if tracker.update(a)] == [250]


def test_reversal_inside_the_sector_ends_the_sweep():
    tracker = SweepTracker(150, 250)
    angles = list(range(150, 201)) + list(range(199, 149, -1))
    done = [(a, tracker.turned) for a in angles if tracker.update(a)]
    assert done == [(199, True), (150, False)]


def test_a_jump_restarts_tracking():
    tracker = SweepTracker(150, 250)
    results = [(tracker.update(a), tracker.restarted) for a in [150, 151, 152, 230, 231]]
    assert results == [(False, False), (False, False), (False, False), (False, True), (False, False)]
    done = [a for a in range(232, 251) if tracker.update(a)]
    assert done == [250] and not tracker.last_sweep_full


@pytest.mark.parametrize("limits", [(None, None), (120, 120)])
@pytest.mark.parametrize("step", [1, 3])
def test_whole_turns(limits, step):
    tracker = SweepTracker(*limits, num_steps=step)
    per_turn = -(-400 // step)  # beams in a turn
    angles = [(120 + i * step) % 400 for i in range(3 * per_turn + 2)]
    done = [i for i, a in enumerate(angles) if tracker.update(a)]
    assert done == [per_turn - 1, 2 * per_turn - 1, 3 * per_turn - 1]


def test_bad_arguments():
    with pytest.raises(ValueError, match="both"):
        SweepTracker(150, None)
    with pytest.raises(ValueError, match="num_steps"):
        SweepTracker(150, 250, num_steps=0)
    with pytest.raises(ValueError, match="start_grads"):
        SweepTracker(400, 250)
    tracker = SweepTracker(150, 250)
    for bad in (-1, 400, 1.5, True):
        with pytest.raises(ValueError, match="angle"):
            tracker.update(bad)
