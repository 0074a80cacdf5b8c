"""
The step record: what sim_node says of each step, as key/value text.

It travels on ``reff/step`` (and, for each finished episode, ``reff/episode``) as one
DiagnosticStatus of key/values.

``reff/step`` holds ``STEP_FIELDS``; ``reff/episode`` holds ``EPISODE_FIELDS``. Floats
travel in ``repr`` (exact), flags as ``True``/``False``, the session as text.
:func:`encode_record` writes one, :func:`read_record` reads a live or bag-decoded one,
:func:`record_problem` says why one cannot be used.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

STEP_FIELDS = ('episode', 'step', 'r_ext', 'dense_reward', 'cost', 'success', 'terminated',
               'truncated', 'episode_start', 'goal_distance', 'goal_visible', 'x', 'y', 'yaw',
               'throttle', 'steering', 'session')
"""What every ``reff/step`` record of sim_node carries, in its order."""

EPISODE_FIELDS = ('episode', 'steps', 'return', 'cost', 'success', 'session')
"""What every ``reff/episode`` record carries."""


def encode_record(name: str, stamp: object, values: dict) -> DiagnosticArray:
    """Pack key/values into a stamped DiagnosticArray (floats in repr, exact)."""
    message = DiagnosticArray()
    message.header.stamp = stamp
    status = DiagnosticStatus(name=name, level=DiagnosticStatus.OK, message='')
    status.values = [KeyValue(key=key, value=repr(float(value)) if isinstance(
        value, (float, np.floating)) else str(value)) for key, value in values.items()]
    message.status = [status]
    return message


TEXT_KEYS = frozenset({'session'})
"""Record keys whose values stay text (a session id may look like a number)."""


def read_record(message: object) -> dict[str, object]:
    """Unpack a sim_node ``reff/step`` or ``reff/episode`` record: ints, floats and bools.

    Works on a live DiagnosticArray and on one decoded from a bag alike.
    """
    values: dict[str, object] = {}
    for pair in message.status[0].values:
        text = pair.value
        if pair.key in TEXT_KEYS:
            values[pair.key] = text
        elif text in ('True', 'False'):
            values[pair.key] = text == 'True'
        else:
            try:
                values[pair.key] = int(text)
            except ValueError:
                values[pair.key] = float(text)
    return values


STEP_RECORD_KEYS = ('episode', 'step', 'r_ext', 'terminated', 'truncated', 'episode_start')
"""What a consumer of ``reff/step`` needs from every record."""


def record_problem(message: object) -> str | None:
    """Return why a ``reff/step`` record cannot be used, or None when it is well formed."""
    if not message.status:
        return 'step record without a status'
    try:
        values = read_record(message)
    except ValueError as error:
        return f'step record with an unreadable value ({error})'
    missing = [key for key in STEP_RECORD_KEYS if key not in values]
    if missing:
        return f'step record without {", ".join(missing)}'
    if not all(isinstance(values[k], bool) for k in ('terminated', 'truncated', 'episode_start')):
        return 'step record whose flags are not True/False'
    if not (isinstance(values['r_ext'], (int, float)) and math.isfinite(values['r_ext'])):
        return 'step record whose r_ext is not a finite number'
    return None
