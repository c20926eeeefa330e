"""The lockstep protocol of the simulator nodes (``sim.lockstep``), wall times injected."""
from __future__ import annotations

from circumnav_ros.sim.lockstep import Lockstep, RESEND, START, STEP, WAIT


def started(timeout: float = 0.2) -> Lockstep:
    """Return a lockstep that started: connected at 0 s, settled by 0.31 s."""
    lock = Lockstep(timeout, settle=0.3)
    assert lock.poll(0.0, True) == WAIT
    assert lock.poll(0.31, True) == START
    return lock


def test_it_starts_once_the_listeners_stayed_connected_for_the_settle_time():
    lock = Lockstep(0.2, settle=0.3)
    assert lock.poll(0.0, False) == WAIT
    assert lock.poll(0.1, True) == WAIT      # connected now ...
    assert lock.poll(0.3, False) == WAIT     # ... lost again: the settle time starts over
    assert lock.poll(0.35, True) == WAIT
    assert lock.poll(0.6, True) == WAIT      # 0.25 s connected
    assert lock.poll(0.66, True) == START
    assert lock.started


def test_a_step_goes_on_once_every_robot_sent_a_range_answered():
    lock = started()
    assert lock.sent([0, 2], (1, 0), now=1.0)
    assert not lock.answer(1)                 # its range was dropped: not waited for
    assert not lock.answer(0)
    assert lock.poll(1.1, True) == WAIT       # robot 2 has 0.1 s left
    assert lock.answer(2)                     # the last answer: step now
    assert not lock.answer(2)                 # a second command is no answer


def test_an_answer_to_an_earlier_step_does_not_count():
    lock = started()
    lock.sent([0], (2, 500), now=1.0)
    assert not lock.answer(0, stamp=(2, 490))  # a TwistStamped answering the step before
    assert lock.answer(0, stamp=(2, 500))


def test_a_plain_twist_answers_whatever_step_is_in_wait():
    lock = started()
    lock.sent([0], (3, 0), now=1.0)
    assert lock.answer(0, stamp=None)


def test_a_step_whose_ranges_were_all_dropped_has_nothing_to_wait_for():
    lock = started()
    assert not lock.sent([], (1, 0), now=1.0)
    assert lock.poll(9.0, True) == WAIT


def test_an_unanswered_first_step_is_sent_again_a_later_one_steps_on():
    lock = started(timeout=0.2)
    lock.sent([0], (0, 0), now=1.0)
    assert lock.poll(1.15, True) == WAIT
    assert lock.poll(1.25, True) == RESEND    # the first range was not heard
    lock.sent([0], (0, 0), now=1.25)          # sent again, the same draws
    assert lock.answer(0)
    lock.sent([0], (0, 10_000_000), now=1.3)
    assert lock.poll(1.45, True) == WAIT
    assert lock.poll(1.55, True) == STEP      # lost or rejected: step on, the command held
