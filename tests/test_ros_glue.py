"""The ROS glue's own pieces on hand-made input: stamp groups and the step record."""

from builtin_interfaces.msg import Time
import numpy as np
import pytest

from reff_ros.stamp_groups import StampGroups
from reff_ros.step_record import encode_record, read_record, record_problem, STEP_FIELDS


def test_a_group_completes_only_with_every_needed_part():
    groups = StampGroups(['scan', 'record'])
    assert groups.add(10, 'scan', 'a') is False
    assert groups.add(20, 'scan', 'b') is False
    assert not groups.is_complete(20)
    assert groups.add(20, 'record', 'c') is True
    assert groups.is_complete(20) and not groups.is_complete(10)
    assert (len(groups), groups.oldest()) == (2, 10)


def test_taking_a_group_drops_the_older_ones_and_says_how_many():
    groups = StampGroups([0, 1])
    for stamp in (5, 7, 9, 12):
        groups.add(stamp, 0, stamp)
    groups.add(9, 1, 'last')
    groups.add(7, 1, 'complete')
    group, older = groups.take(9)
    assert group == {0: 9, 1: 'last'} and older == [(5, False), (7, True)]
    assert 12 in groups and 5 not in groups and len(groups) == 1
    assert groups.clear() == 1 and len(groups) == 0 and groups.oldest() is None


def test_groups_expire_by_the_arrival_of_their_first_part(monkeypatch):
    now = [100.0]
    monkeypatch.setattr('reff_ros.stamp_groups.time.monotonic', lambda: now[0])
    groups = StampGroups(['scan'])
    groups.add(1, 'other', None)
    now[0] = 100.4
    groups.add(2, 'other', None)
    groups.add(1, 'more', None)  # a later part does not renew the group
    groups.add(3, 'scan', None)
    now[0] = 100.6
    assert groups.expire(0.5) == [(1, False)]
    assert groups.oldest() == 2
    now[0] = 101.0
    assert groups.expire(0.5) == [(2, False), (3, True)]  # 3 was complete, never taken


def test_a_late_call_ages_groups_by_max_step_only(monkeypatch):
    now = [0.0]
    monkeypatch.setattr('reff_ros.stamp_groups.time.monotonic', lambda: now[0])
    groups = StampGroups(['scan'])
    groups.add(1, 'other', None)
    # The node was not running for 0.6 s: the group aged 0.1 s of it.
    now[0] = 0.6
    assert groups.expire(0.52, max_step=0.1) == []
    # Called on time again, it ages by the time that passed: 0.1 + 9 x 0.05 > 0.52.
    for k in range(1, 10):
        now[0] = 0.6 + 0.05 * k
        assert groups.expire(0.52, max_step=0.1) == ([(1, False)] if k == 9 else []), k
    assert len(groups) == 0


def test_the_step_record_round_trips_exactly():
    values = {'episode': 3, 'step': 0, 'r_ext': 0.1 + 0.2, 'success': False,
              'terminated': True, 'x': np.float32(1.5), 'session': '12345'}
    message = encode_record('reff/step', Time(sec=1, nanosec=2), values)
    assert message.status[0].name == 'reff/step'
    back = read_record(message)
    assert back == {'episode': 3, 'step': 0, 'r_ext': 0.30000000000000004, 'success': False,
                    'terminated': True, 'x': 1.5, 'session': '12345'}
    assert type(back['episode']) is int and type(back['session']) is str


@pytest.mark.parametrize('change, reason', [
    (lambda v: v.pop('r_ext'), 'step record without r_ext'),
    (lambda v: v.update(terminated=1), 'step record whose flags are not True/False'),
    (lambda v: v.update(r_ext=float('nan')), 'step record whose r_ext is not a finite number'),
    (lambda v: v.update(step='two'), 'step record with an unreadable value'),
])
def test_a_step_record_that_cannot_be_used_says_why(change, reason):
    values = dict.fromkeys(STEP_FIELDS, 0)
    values.update(r_ext=0.0, terminated=False, truncated=False, episode_start=True,
                  success=False, goal_visible=True, session='s')
    assert record_problem(encode_record('reff/step', Time(), values)) is None
    change(values)
    assert record_problem(encode_record('reff/step', Time(), values)).startswith(reason)
