"""reff_bringup: the launch file mirrors reff_stack, and the parameter files reach the nodes.

There is no ``launch`` / ``launch_ros`` on PyPI, so the launch file is read as source
(``ast``), never imported; the parameter files are given to the installed nodes with
``--ros-args --params-file``, and what each node then holds is read back over its
parameter services.
"""

import ast
from contextlib import ExitStack
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
import yaml

from conftest import REPO
from reff_bringup.stack import build_parser
from reff_policy.checkpoint import trained_simulator
from reff_ros.node_runner import NODE_EXECUTOR
from ros_helpers import finish, fresh_domain, ros_context, spin_until

BRINGUP = REPO / 'ros_ws' / 'src' / 'reff_bringup'
LAUNCH = BRINGUP / 'launch' / 'reff_stack.launch.py'
STACK = BRINGUP / 'reff_bringup' / 'stack.py'
PARAMS = BRINGUP / 'params'
BIN = Path(sys.executable).parent
CHECKPOINT = REPO / 'results' / 'navigation1_2M' / 'reff_navigation1_seed1.pt'
RCLPY_OWN = {'use_sim_time', 'start_type_description_service'}
"""Parameters rclpy declares on every node."""


# ------------------------------------------------------------------ the launch file
def _functions(tree: ast.AST) -> dict[str, ast.FunctionDef]:
    return {f.name: f for f in ast.walk(tree) if isinstance(f, ast.FunctionDef)}


def parameter_names(tree: ast.AST, expression: ast.AST, seen: set | None = None) -> set[str]:
    """Return the parameter names ``expression`` can set.

    They are the string keys of its dict literals and the ``name:=`` of its f-strings,
    followed into the functions of ``tree`` that it calls.
    """
    seen = set() if seen is None else seen
    functions = _functions(tree)
    names = set()
    for node in ast.walk(expression):
        if isinstance(node, ast.Dict):
            names |= {k.value for k in node.keys
                      if isinstance(k, ast.Constant) and isinstance(k.value, str)}
        elif isinstance(node, ast.JoinedStr) and isinstance(node.values[0], ast.Constant):
            head = node.values[0].value
            if head.endswith(':=') and len(head) > 2:
                names.add(head[:-2])
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in functions and node.func.id not in seen):
            seen.add(node.func.id)
            names |= parameter_names(tree, functions[node.func.id], seen)
    return names


def stack_parameters() -> dict[tuple[str, str], set[str]]:
    """Return, per (package, executable), the parameters reff_stack's node_commands passes."""
    tree = ast.parse(STACK.read_text())
    body = _functions(tree)['node_commands']
    returned = next(n.value for n in ast.walk(body) if isinstance(n, ast.Return))
    found = {}
    for value in returned.values:
        # command('<package>.<executable>', {parameters})
        module = value.args[0].value
        package, executable = module.split('.')
        found[package, executable] = parameter_names(tree, value)
    return found


def launch_nodes() -> dict[tuple[str, str], set[str]]:
    """Return, per (package, executable) the launch file starts, the parameters it sets."""
    tree = ast.parse(LAUNCH.read_text())
    found = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'Node':
            keywords = {k.arg: k.value for k in call.keywords if k.arg}
            key = (keywords['package'].value, keywords['executable'].value)
            assert key not in found, f'{key} started twice'
            found[key] = parameter_names(tree, keywords['parameters'])
    return found


def test_the_launch_file_starts_the_three_nodes_with_every_parameter_reff_stack_passes():
    expected = stack_parameters()
    assert set(expected) == {('reff_sim', 'sim_node'), ('reff_reward_ros', 'reward_node'),
                             ('reff_policy', 'policy_node')}
    # What the stack's code passes: the lockstep session and executor for all three, the
    # trained simulator for the sim node, online training for the policy.
    assert {'executor', 'session', 'lockstep', 'task', 'level',
            'max_episode_steps'} <= expected['reff_sim', 'sim_node']
    assert {'checkpoint', 'mode', 'total_steps'} <= expected['reff_policy', 'policy_node']
    assert launch_nodes() == expected
    # The trained simulator (robot, fade, layouts, cost) reaches the sim node by one function
    # in both: the stack's trained_setting, which the launch file calls too.
    assert set(trained_simulator({})) == {'robot_model', 'fade_mode', 'layout_mode',
                                          'cost_coefficient'}
    for path in (STACK, LAUNCH):
        tree = ast.parse(path.read_text())
        called = {getattr(call.func, 'id', None) for call in ast.walk(tree)
                  if isinstance(call, ast.Call)}
        assert 'trained_setting' in called, path


def test_the_launch_file_takes_every_reff_stack_option():
    tree = ast.parse(LAUNCH.read_text())
    table = next(n.value for n in tree.body if isinstance(n, ast.Assign)
                 and getattr(n.targets[0], 'id', None) == 'ARGUMENTS')
    arguments = {entry.elts[0].value for entry in table.elts}
    options = {action.dest for action in build_parser()._actions} - {'help'}
    # ros2 launch runs until Ctrl-C: --duration has no counterpart.
    assert arguments == options - {'duration'} | {'params_file'}
    # Every LaunchConfiguration it reads is one it declares (or ros2 launch's own prefix).
    read = {call.args[0].value for call in ast.walk(tree) if isinstance(call, ast.Call)
            and getattr(call.func, 'id', None) == 'LaunchConfiguration'
            and isinstance(call.args[0], ast.Constant)}
    assert read <= arguments | {'launch-prefix'}


def test_the_launch_file_writes_its_random_policy_as_reff_stack_does():
    # The same seeded writer, so that a launched online training repeats as reff_stack's does.
    tree = ast.parse(LAUNCH.read_text())
    called = {getattr(call.func, 'id', None) for call in ast.walk(tree)
              if isinstance(call, ast.Call)}
    assert 'write_random_policy' in called and not {'ActorCritic', 'save_checkpoint'} & called


# ------------------------------------------------------------------ the parameter files
class NodeProcess:
    """An installed node executable on a domain of its own, its output read as it comes."""

    def __init__(self, executable: str, *arguments: str) -> None:
        self.name = executable
        self.domain = fresh_domain()
        self.lines: list[str] = []
        self.process = subprocess.Popen(
            [str(BIN / executable), '--ros-args', *arguments], stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True,
            env=dict(os.environ, ROS_DOMAIN_ID=str(self.domain), PYTHONUNBUFFERED='1'))
        threading.Thread(target=lambda: self.lines.extend(iter(self.process.stdout.readline,
                                                               '')), daemon=True).start()

    def wait_for(self, text: str, timeout: float = 120.0) -> str:
        """Return the first line holding ``text`` (the first start compiles kernels)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = next((line for line in list(self.lines) if text in line), None)
            if line is not None:
                return line
            assert self.process.poll() is None, ''.join(self.lines)
            time.sleep(0.05)
        raise AssertionError(f'{self.name}: no {text!r} in {timeout:g} s:\n' + ''.join(self.lines))

    def parameters(self) -> dict[str, object]:
        """Return every parameter the node holds, read over its parameter services."""
        with ros_context(self.domain) as context:
            node = Node('reff_parameter_reader', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            client = AsyncParameterClient(node, self.name)
            assert spin_until(executor, client.services_are_ready, 30.0), self.name
            listed = client.list_parameters()
            assert spin_until(executor, listed.done, 30.0)
            names = list(listed.result().result.names)
            values = client.get_parameters(names)
            assert spin_until(executor, values.done, 30.0)
            return {n: parameter_value_to_python(v)
                    for n, v in zip(names, values.result().values)}

    def stop(self) -> None:
        """SIGINT the node and check that it ended cleanly (killed if it hangs)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        output = finish(self.process, 30.0)
        assert self.process.returncode == 0, ''.join(self.lines) + output


def section(path: Path, node: str) -> dict[str, object]:
    document = yaml.safe_load(path.read_text())
    return dict(document[node]['ros__parameters'])


@pytest.fixture
def nodes():
    """Start NodeProcesses; stop each however the test ends, none left behind."""
    with ExitStack() as stack:
        def start(*command: str) -> NodeProcess:
            process = NodeProcess(*command)
            stack.callback(process.stop)
            return process
        yield start


def test_sim_yaml_has_a_section_per_node_of_the_stack():
    assert set(yaml.safe_load((PARAMS / 'sim.yaml').read_text())) == {
        'sim_node', 'reward_node', 'policy_node'}
    # Values the node's defaults do not have: the reward node's section shows that the file
    # reaches it.
    assert section(PARAMS / 'sim.yaml', 'reward_node')['use_step_records'] is True


def sim_yaml_case(name: str, folder: Path) -> tuple[list[str], str, dict, str]:
    """Return a node's arguments, its start-up line's marker, parameters and line text.

    The parameters are those it must hold; the text, what its start-up line must say.
    """
    path = PARAMS / 'sim.yaml'
    expected = section(path, name)
    if name == 'sim_node':
        # Its section holds only defaults: a copy with another task and seed shows that the
        # file is what the node reads.
        copy = yaml.safe_load(path.read_text())
        copy[name]['ros__parameters'].update(task='fading', level=2, seed=7)
        path = folder / 'sim.yaml'
        path.write_text(yaml.safe_dump(copy))
        return ['--params-file', str(path)], 'categories', dict(
            expected, task='fading', level=2, seed=7), 'fading2 seed 7'
    if name == 'reward_node':
        return (['--params-file', str(path)], 'listening on', expected,
                'scan/{buttons,goal,hazards,gremlins}, goal from goal')
    # In train mode policy_node declares its training parameters too; it writes nowhere here.
    overrides = {'checkpoint': str(CHECKPOINT), 'mode': 'train',
                 'output': str(folder / 'online.pt')}
    return (['--params-file', str(path),
             *(f for k, v in overrides.items() for f in ('-p', f'{k}:={v}'))],
            'bins', dict(expected, **overrides), 'navigation1')


@pytest.mark.parametrize('name', ['sim_node', 'reward_node', 'policy_node'])
def test_sim_yaml_sets_every_parameter_the_node_declares(name, nodes, tmp_path):
    arguments, banner, expected, text = sim_yaml_case(name, tmp_path)
    process = nodes(name, *arguments)
    line = process.wait_for(banner)
    assert text in line, line
    held = process.parameters()
    # Every key is one the node declares (an undeclared one would be ignored silently), and
    # every parameter it declares is in the file.
    assert set(held) - RCLPY_OWN == set(expected)
    assert {k: held[k] for k in expected} == expected


def test_real_robot_yaml_configures_reward_node_for_a_lidar(nodes):
    path = PARAMS / 'real_robot.yaml'
    assert set(yaml.safe_load(path.read_text())) == {'reward_node'}
    expected = section(path, 'reward_node')
    assert expected['goal_category'] == '' and expected['categories'] == ['obstacles']
    process = nodes('reward_node', '--params-file', str(path))
    assert 'listening on scan/{obstacles}, goal from goal_point' in process.wait_for(
        'listening on')
    held = process.parameters()
    assert set(expected) <= set(held) - RCLPY_OWN
    assert {k: held[k] for k in expected} == expected


def test_a_node_started_without_parameters_spins_on_the_default_executor(nodes):
    process = nodes('reward_node')
    process.wait_for('listening on')
    assert process.parameters()['executor'] == NODE_EXECUTOR == 'events'
