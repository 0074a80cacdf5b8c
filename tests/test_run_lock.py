"""One trainer per run folder: a second one is refused and the first's files are left alone."""

import os
import signal
import subprocess
import sys

import pytest

from reff_policy.run_lock import RunFolderBusy, RunLock

TINY = ['--task', 'fading', '--level', '0', '--method', 'ppo', '--seed', '1',
        '--total-steps', '64', '--num-envs', '1', '--rollout-steps', '32',
        '--minibatch-size', '32', '--max-episode-steps', '50', '--no-tensorboard']


def test_a_held_run_folder_is_refused_with_its_holders_pid_until_it_is_let_go(tmp_path):
    with RunLock(tmp_path):
        with pytest.raises(RunFolderBusy, match=f'pid {os.getpid()}'):
            with RunLock(tmp_path):
                pass
    with RunLock(tmp_path) as lock:
        assert lock.descriptor is not None
    assert lock.descriptor is None


def test_a_killed_holder_leaves_no_lock_behind(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import sys, time; from reff_policy.run_lock import RunLock\n'
         'with RunLock(sys.argv[1]):\n    print("held", flush=True); time.sleep(60)',
         str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'held'
        with pytest.raises(RunFolderBusy, match=f'pid {holder.pid}'):
            with RunLock(tmp_path):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=10)
        holder.stdout.close()
    with RunLock(tmp_path):
        pass


def test_reff_train_refuses_a_run_folder_another_process_is_training(tmp_path):
    folder = tmp_path / 'fading0__ppo__1'
    folder.mkdir()
    rows = 'update,global_step\n1,32\n2,64\n'
    (folder / 'metrics.csv').write_text(rows)
    command = [sys.executable, '-m', 'reff_policy.train', '--resume', *TINY,
               '--output', str(tmp_path)]
    with RunLock(folder):
        refused = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 3, refused.stdout + refused.stderr
    assert f'being trained by another process (pid {os.getpid()})' in refused.stderr
    assert (folder / 'metrics.csv').read_text() == rows
    assert sorted(p.name for p in folder.iterdir()) == ['.lock', 'metrics.csv']


def test_a_grid_over_a_run_another_process_trains_stops_and_says_so(tmp_path):
    from reff_policy.benchmark import main

    runs = tmp_path / 'runs'
    folder = runs / 'fading0__ppo__1'
    folder.mkdir(parents=True)
    small = '--num-envs 1 --rollout-steps 32 --minibatch-size 32 --max-episode-steps 50'
    with RunLock(folder), pytest.raises(RuntimeError, match='another process is training'):
        main(['--tasks', 'fading0', '--methods', 'ppo', '--seeds', '1', '--total-steps', '64',
              '--episodes', '1', '--train-args', small, '--runs', str(runs),
              '--output', str(tmp_path / 'out')])
    assert sorted(p.name for p in folder.iterdir()) == ['.lock']
