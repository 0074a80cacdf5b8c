"""Keep DDS discovery on this machine unless the user chose otherwise, and run nodes."""

from collections.abc import Callable
import ctypes
import faulthandler
import os
import signal
import sys
import threading
import time

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def localhost_by_default() -> None:
    """Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST when the environment does not set it.

    Call before ``rclpy.init``. On a real robot, set the variable (e.g. SUBNET) to
    talk to other machines.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


PARENT_PID_VARIABLE = 'REFF_PARENT_PID'
"""Set by a launcher (reff_stack, reff_demo) to its pid: the node then ends with it."""
_PR_SET_PDEATHSIG = 1


def die_with_launcher() -> None:
    """End this process (SIGTERM, so it stops cleanly) when its launcher dies.

    Whatever ends the launcher, SIGKILL included, its nodes must not live on. On
    Linux the kernel sends the signal (``PR_SET_PDEATHSIG``); elsewhere a thread
    watches the parent pid. A no-op unless ``REFF_PARENT_PID`` names the parent.
    """
    text = os.environ.get(PARENT_PID_VARIABLE, '')
    if not text.isdigit():
        return
    launcher = int(text)
    armed = False
    if sys.platform.startswith('linux'):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != launcher:  # it died before the signal was armed: nothing to serve
        sys.exit(0)
    if not armed:
        threading.Thread(target=_watch_parent, args=(launcher,), daemon=True).start()


def _watch_parent(launcher: int) -> None:
    while os.getppid() == launcher:
        time.sleep(1.0)
    os.kill(os.getpid(), signal.SIGTERM)


class StopRequest:
    """SIGINT, SIGTERM and SIGHUP stop the node, and are remembered.

    Outside a spin loop (a node's constructor, a recorder's or player's own loop) the
    first signal raises KeyboardInterrupt. Inside :func:`spin_node`'s loop it only sets
    :attr:`requested`, which the loop reads between bounded waits: an exception raised
    through the executor's C++ dispatch is logged as a fatal callback error, and could
    leave a node that is still running after its launcher gave up on it. A signal that
    lands while rclpy converts a message surfaces as a pybind ``RuntimeError`` rather
    than KeyboardInterrupt; :attr:`requested` tells that case from a real failure.
    """

    def __init__(self) -> None:
        """Install the handlers (main thread only)."""
        self.requested = False
        self.spinning = False
        signal.signal(signal.SIGINT, self._handle)
        signal.signal(signal.SIGTERM, self._handle)
        signal.signal(signal.SIGHUP, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        if self.requested:
            return  # already stopping: let the clean-up finish
        self.requested = True
        if not self.spinning:
            raise KeyboardInterrupt


STACK_SIGNAL = signal.SIGUSR1
"""A node executable prints every thread's stack on this signal (``kill -USR1 <pid>``): a
launcher sends it to a node that does not stop, before killing it."""


def init_for_main(args: list[str] | None = None) -> StopRequest:
    """``rclpy.init`` for a node executable: loopback by default, our stop handling."""
    localhost_by_default()
    die_with_launcher()
    faulthandler.register(STACK_SIGNAL, all_threads=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    global _stop
    _stop = StopRequest()
    return _stop


_stop: StopRequest | None = None
"""This process's stop handling, once :func:`init_for_main` installed it."""


BAD_INPUT = (ValueError, InvalidParameterValueException, InvalidParameterTypeException)
"""What a bad parameter raises: a node's own check, or a value outside its descriptor's range
or of the wrong type (rclpy's other parameter errors are faults in the code, not bad input)."""


def run_node(make_node: Callable[[], Node], run: Callable[[Node], int],
             args: list[str] | None = None, name: str | None = None,
             refuse_while_running: bool = True) -> tuple[int, Node | None]:
    """Run a node executable with the Jazzy init/shutdown idiom; return (code, node).

    ``run(node)`` does the work and returns the exit code. Ctrl-C and SIGTERM end it
    cleanly; the node is destroyed (its ``destroy_node`` does any closing) and rclpy
    shut down whatever happens. With ``name``, a ValueError or a parameter outside its
    declared range or type (bad input) is printed as ``name: reason`` and gives code 2
    (while ``run`` works too unless ``refuse_while_running`` is false: there it is a
    fault, with its traceback); without, it propagates.
    """
    stop = init_for_main(args)
    node = None
    code = 0
    try:
        node = make_node()
        code = run(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not stop.requested:
            raise
    except BAD_INPUT as error:
        if name is None or (node is not None and not refuse_while_running):
            raise
        print(f'{name}: {error}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code, node


EXECUTORS = ('single_threaded', 'events')
"""The executors a node can spin on (its ``executor`` parameter): the SingleThreadedExecutor
or rclpy's experimental EventsExecutor (dispatch in C++)."""

NODE_EXECUTOR = 'events'
"""What sim_node, reward_node and policy_node spin on unless told: the EventsExecutor, faster
than the SingleThreadedExecutor and, in lockstep, giving the same online training bit for bit
(docs/nodes.md, Executors); the recorder cannot use it."""


def make_executor(node: Node, default: str = 'single_threaded',
                  refused: dict[str, str] | None = None) -> Executor:
    """Return the executor the node's ``executor`` parameter names, with the node added.

    Declares the read-only parameter (``default`` unless overridden) on first use;
    ValueError for an unknown name or one in ``refused`` (name -> why not here).
    """
    refused = refused or {}
    if not node.has_parameter('executor'):
        allowed = [name for name in EXECUTORS if name not in refused]
        node.declare_parameter('executor', default, ParameterDescriptor(
            description=f'the executor that spins this node: {" or ".join(allowed)}',
            read_only=True))
    name = node.get_parameter('executor').value
    if name in refused:
        raise ValueError(f'executor {name!r} is not for {node.get_name()}: {refused[name]}')
    if name not in EXECUTORS:
        raise ValueError(f'executor must be one of {", ".join(EXECUTORS)}, got {name!r}')
    executor = (EventsExecutor(context=node.context) if name == 'events'
                else SingleThreadedExecutor(context=node.context))
    executor.add_node(node)
    return executor


def _spin(node: Node, executor: Executor) -> int:
    stop = _stop if _stop is not None else StopRequest()
    # A bounded wait: Python runs the signal handler only between waits, and the loop
    # reads what it set. A node that sets ``finished`` (policy_node after online
    # training) ends the loop too.
    stop.spinning = True
    try:
        while not stop.requested and not getattr(node, 'finished', False):
            executor.spin_once(timeout_sec=0.2)
    finally:
        stop.spinning = False
        # As rclpy.spin leaves it: the node out of the executor before it is destroyed, so
        # that no executor still holds its entities (and their event callbacks) then.
        executor.remove_node(node)
        executor.shutdown()
    return 0


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None,
              name: str | None = None) -> int:
    """Spin one node until Ctrl-C (or SIGTERM), or until it sets ``finished``; return its code.

    With ``name``, a bad parameter at construction (the ``executor`` one included) is one
    line and code 2 (see :func:`run_node`).
    """
    executors = []

    def make() -> Node:
        node = make_node()
        try:
            executors.append(make_executor(node, NODE_EXECUTOR))
        except BAD_INPUT:
            node.destroy_node()
            raise
        return node

    return run_node(make, lambda node: _spin(node, executors[0]), args, name,
                    refuse_while_running=False)[0]
