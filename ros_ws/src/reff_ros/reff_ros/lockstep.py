"""
The lockstep protocol between sim_node and the nodes that answer it (ROS-free).

In lockstep the simulator publishes one observation (scans, IMU, odometry and
its ``reff/step`` record, all with one stamp) and advances only when the
command answering that observation arrives: a ``TwistStamped`` whose header
carries the observation's stamp. Two things keep strangers out:

* a **session**: every sim_node start has a session id of its own (a name, given
  or drawn, and a fresh random part), written into each step record. Its *tag*
  (1 ns to 1 ms) is added to every stamp of that start, so every message of a
  session, a LaserScan as much as a record or a command, says which session it
  belongs to; a leftover or restarted simulator on the same domain, whose
  streams share the topics and simulated times, never matches, even when it was
  started with the same name.
* **order**: each observation is answered once, never one older than the last
  answered; the simulator applies exactly one command per observation and drops
  every other with its reason. A lost message cannot hang a run: the
  simulator re-publishes the pending observation after a stall, and the
  answering node re-sends the command it already chose for it.
"""

from collections import Counter
import secrets
import zlib

TAG_MODULUS = 1_000_000
"""Stamps of a session are ``tick * dt + tag`` with the tag in [1, TAG_MODULUS) ns; dt is a
whole number of milliseconds (the simulator checks), so the tag is the stamp modulo
TAG_MODULUS and two sessions share one with odds of one in a million."""


def new_session(name: str = '') -> str:
    """Return a fresh session id: ``name`` (default 's') and a random part."""
    return f'{name or "s"}-{secrets.token_hex(6)}'


def session_name(session: str) -> str:
    """Return the name part of a session id ('' when it has none)."""
    return session.rpartition('-')[0]


def session_tag(session: str) -> int:
    """Return the nanoseconds that ``session`` adds to each of its stamps."""
    return 1 + zlib.crc32(session.encode('utf-8')) % (TAG_MODULUS - 1)


def check_tick(tick_ns: int) -> None:
    """Raise ValueError unless a simulator tick keeps the stamps' tags readable."""
    if tick_ns <= 0 or tick_ns % TAG_MODULUS:
        raise ValueError(f'the simulation step must be a whole number of milliseconds for '
                         f'lockstep sessions, got {tick_ns} ns')


def in_session(stamp_ns: int, session: str) -> bool:
    """Tell whether a stamp belongs to ``session``."""
    return stamp_ns % TAG_MODULUS == session_tag(session)


class CommandGate:
    """The simulator's side: exactly one command per published observation.

    :meth:`expect` names the observation now waiting for its answer;
    :meth:`admit` says whether a command's stamp answers it, or why it is dropped.
    """

    def __init__(self, session: str) -> None:
        """Gate the commands of ``session``."""
        self.session = session
        self.pending: int | None = None
        self.last_answered: int | None = None

    def expect(self, stamp_ns: int) -> None:
        """Wait for the answer to the observation stamped ``stamp_ns``."""
        self.pending = stamp_ns

    def admit(self, stamp_ns: int) -> str | None:
        """Return None if a command stamped ``stamp_ns`` answers the pending observation.

        Otherwise return the reason it is dropped.
        """
        if self.pending is not None and stamp_ns == self.pending:
            self.last_answered, self.pending = stamp_ns, None
            return None
        if not in_session(stamp_ns, self.session):
            return 'another session'
        if stamp_ns == self.last_answered:
            return 'duplicate'
        newest = self.pending if self.pending is not None else self.last_answered
        if newest is not None and stamp_ns < newest:
            return 'stale stamp'
        return 'future stamp'


class ObservationGate:
    """The answering side: one session's observations, each once, in stamp order.

    It follows the first session whose step record it sees, of the name given
    (any name when '').
    """

    def __init__(self, name: str = '') -> None:
        """Follow the first session called ``name`` (any when '')."""
        self.name = name
        self.session: str | None = None
        self.last_answered = -1
        self.dropped: Counter = Counter()

    def stamp_problem(self, stamp_ns: int) -> str | None:
        """Return why a message stamped ``stamp_ns`` cannot belong to a new observation."""
        if self.session is not None and not in_session(stamp_ns, self.session):
            return 'another session'
        if stamp_ns < self.last_answered:
            return 'older than the last answered'
        return None

    def record_problem(self, record: dict) -> str | None:
        """Return why a step record is not this session's (adopting the first session)."""
        session = record.get('session')
        if session is None:
            return None  # a simulator without sessions: stamps alone order the run
        session = str(session)
        if self.session is None:
            if self.name and session_name(session) != self.name:
                return 'another session'
            self.session = session
        return None if session == self.session else 'another session'

    def drop(self, reason: str) -> None:
        """Count one message dropped for ``reason``."""
        self.dropped[reason] += 1

    def answer(self, stamp_ns: int) -> None:
        """Record that the observation stamped ``stamp_ns`` has been answered."""
        self.last_answered = stamp_ns
