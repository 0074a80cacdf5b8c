"""
``make mutation``: mutmut over the reward core, PPO's maths, the pseudo-LiDAR and the task rules.

mutmut 3 copies what it mutates into ``mutants/`` and puts that folder first on
``sys.path``; it names a mutant after the file's path (``reff_sim/lidar.py`` ->
``reff_sim.lidar``). The packages live at ``ros_ws/src/<pkg>/<pkg>``, so this
script lays out copies of a commit's packages and tests (HEAD unless
``--revision``; ``--revision worktree`` takes the working tree as it is) in a work
folder outside the repository (``/tmp/reff-mutation`` unless ``--work``), with
each package folder at the top. Nothing in the working tree is touched, so others
can edit and test meanwhile; the editable installs in .venv lose to the copy
because their finders come after ``sys.path``.

Each target of ``tools/mutmut.cfg`` (``[target NAME]``) is a mutmut project of its
own in ``<work>/<NAME>``: the common ``[mutmut]`` settings plus the target's file
(``only_mutate``) and tests, so generation and the traced run cover that target
only. One ``mutmut run --max-children 1`` per target: one process at a time.

Numba: the mutants run with ``NUMBA_DISABLE_JIT=1``, under which ``numba.njit``
returns the Python function itself. mutmut never mutates a decorated function,
so the copy blanks the ``@numba.njit(...)`` lines (the same functions, line
numbers kept); the kernels are then mutated and tested as plain Python.

A target may narrow its mutants by name (``mutants``, e.g. point_env's reward
rules) and by line (``lines``: the trainer's bootstrap and GAE blocks inside
``Trainer._train``, run's body; a mutant is run when every line it changes lies in a block).
Survivors are printed with their diffs, and ``<work>/summary.json`` gets exact
counts per target.
"""

import argparse
import configparser
import fnmatch
import io
import json
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tarfile
import time

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'tools' / 'mutmut.cfg'
PACKAGES = ('reff_reward', 'reff_sim', 'reff_policy')
NJIT = re.compile(r'^[ \t]*@numba\.njit\([^)]*\)[ \t]*$', re.MULTILINE)
DETECTED = ('killed', 'timeout', 'caught by type check')
"""mutmut statuses that count as a killed mutant in the score (a timeout is a detected hang)."""


def targets() -> dict[str, dict]:
    """Return the targets of tools/mutmut.cfg by name, in file order."""
    parser = configparser.ConfigParser()
    parser.read(CONFIG, encoding='utf-8')
    found = {}
    for section in parser.sections():
        if section.startswith('target '):
            entry = parser[section]
            found[section.split(None, 1)[1]] = {
                'file': entry['file'], 'mutants': entry['mutants'].split(),
                'lines': [line.strip() for line in entry.get('lines', '').splitlines()
                          if line.strip()],
                'tests': entry['tests'].split()}
    return found


def export(revision: str | None, folder: Path) -> Path:
    """Return a folder with the packages, tests and pytest.ini of ``revision`` (None: the tree)."""
    if revision is None:
        return REPO
    archive = subprocess.run(['git', 'archive', '--format=tar', revision, '--', 'ros_ws/src',
                              'tests', 'pytest.ini'], cwd=REPO, check=True,
                             capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter='data')
    return folder


def prepare_base(work: Path, revision: str | None) -> Path:
    """Lay out the packages (kernels undecorated), tests and pytest.ini once in ``work/base``."""
    base = work / 'base'
    if base.exists():
        shutil.rmtree(base)
    base.mkdir(parents=True)
    source = export(revision, work / 'source')
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc')
    for package in PACKAGES:
        shutil.copytree(source / 'ros_ws' / 'src' / package / package, base / package,
                        ignore=ignore)
        for path in (base / package).rglob('*.py'):
            text = path.read_text()
            stripped = NJIT.sub('', text)
            if stripped != text:
                path.write_text(stripped)
    shutil.copytree(source / 'tests', base / 'tests', ignore=ignore)
    shutil.copy2(source / 'pytest.ini', base / 'pytest.ini')
    if source != REPO:
        shutil.rmtree(source)
    return base


def prepare_target(base: Path, folder: Path, target: dict) -> list[str]:
    """Make ``folder`` the mutmut project of ``target``; return the tests it runs."""
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(base, folder)
    tests = []
    for test in target['tests']:
        if (folder / test.split('::')[0]).is_file():
            tests.append(test)
        else:
            print(f'warning: {test} is not in the copied revision; left out', flush=True)
    parser = configparser.ConfigParser()
    parser.read(CONFIG, encoding='utf-8')
    common = dict(parser['mutmut'])
    common['only_mutate'] = '\n' + target['file']
    common['pytest_add_cli_args_test_selection'] = '\n' + '\n'.join(tests)
    setup = configparser.ConfigParser()
    setup['mutmut'] = common
    with open(folder / 'setup.cfg', 'w', encoding='utf-8') as stream:
        setup.write(stream)
    return tests


def environment() -> dict[str, str]:
    """Return the environment of the mutmut runs: no JIT, one thread."""
    env = dict(os.environ)
    env.update(NUMBA_DISABLE_JIT='1', OMP_NUM_THREADS='1', OPENBLAS_NUM_THREADS='1',
               MKL_NUM_THREADS='1', PYTHONDONTWRITEBYTECODE='1')
    return env


def mutmut(folder: Path, arguments: list[str], log: Path) -> int:
    """Run the mutmut command line in ``folder`` with its output going to ``log``."""
    command = [str(Path(sys.executable).with_name('mutmut')), *arguments]
    with open(log, 'w') as stream:
        return subprocess.run(command, cwd=folder, env=environment(), stdout=stream,
                              stderr=subprocess.STDOUT).returncode


def exit_codes(folder: Path, path: str) -> dict[str, int | None]:
    """Return mutmut's exit code per mutant of ``path`` (None: not run)."""
    meta = folder / 'mutants' / (path + '.meta')
    if not meta.is_file():
        return {}
    return json.loads(meta.read_text())['exit_code_by_key']


def diff(folder: Path, name: str, path: str) -> str:
    """Return the diff that mutant ``name`` of file ``path`` applies."""
    from mutmut.configuration import reset_config
    from mutmut.mutation.diff_apply import get_diff_for_mutant
    cwd = os.getcwd()
    os.chdir(folder)
    reset_config()  # mutmut caches the setup.cfg it read first; each target has its own
    try:
        return get_diff_for_mutant(name, path=path)
    finally:
        os.chdir(cwd)


def changed_lines(folder: Path, name: str, path: str) -> list[str]:
    """Return the original lines (stripped) that mutant ``name`` of ``path`` changes."""
    return [line[1:].strip() for line in diff(folder, name, path).splitlines()
            if line.startswith('-') and not line.startswith('---')]


def in_blocks(folder: Path, target: dict, names: list[str]) -> list[str]:
    """Return the mutants whose changed lines all lie in the target's blocks of lines."""
    lines = [line.strip() for line in (folder / target['file']).read_text().splitlines()]
    region = set()
    markers = target['lines']
    for first, last in zip(markers[::2], markers[1::2]):
        start, end = lines.index(first), lines.index(last)
        region.update(line for line in lines[start:end + 1] if line)
    return [name for name in names
            if (changed := changed_lines(folder, name, target['file'])) and set(changed) <= region]


def status_of(code: int | None) -> str:
    """Return mutmut's word for an exit code."""
    from mutmut.stats import status_by_exit_code
    return status_by_exit_code[code]


def run_target(work: Path, base: Path, name: str, target: dict) -> dict:
    """Run one target's mutants; return its entry of the summary."""
    folder = work / name
    started = time.monotonic()
    tests = prepare_target(base, folder, target)
    logs = work / 'logs'
    names = target['mutants']
    if target['lines']:
        # Generate the mutants (and trace the tests) first, then run those in the blocks.
        mutmut(folder, ['run', '--max-children', '1', 'no-such-mutant'],
               logs / f'{name}.generate.log')
        known = [n for n in exit_codes(folder, target['file'])
                 if any(fnmatch.fnmatch(n, pattern) for pattern in names)]
        names = in_blocks(folder, target, known)
    code = mutmut(folder, ['run', '--max-children', '1', *names], logs / f'{name}.log')
    return {'file': target['file'], 'tests': tests, 'names': names, 'mutmut_exit': code,
            'seconds': round(time.monotonic() - started, 1)}


def report(work: Path, summary: dict, show: bool) -> list[tuple]:
    """Count each target's statuses into ``summary``; print survivors' diffs if ``show``."""
    rows = []
    for name, entry in summary.items():
        folder = work / name
        chosen = {n: c for n, c in exit_codes(folder, entry['file']).items()
                  if n in entry['names'] or any(fnmatch.fnmatch(n, p) for p in entry['names'])}
        counts: dict[str, int] = {}
        survivors = []
        for mutant, code in sorted(chosen.items()):
            status = status_of(code)
            counts[status] = counts.get(status, 0) + 1
            if status not in DETECTED:
                survivors.append((mutant, status))
        entry['counts'] = counts
        entry['survivors'] = [mutant for mutant, _ in survivors]
        rows.append((name, counts.get('killed', 0), counts.get('survived', 0),
                     counts.get('timeout', 0), len(chosen), entry['seconds']))
        if show:
            for mutant, status in survivors:
                print(f'\n=== {status}: {mutant}')
                print(diff(folder, mutant, entry['file']))
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the targets; print survivors and per-target counts."""
    known = targets()
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('targets', nargs='*', metavar='TARGET',
                        help=f'targets to run (default all): {", ".join(known)}')
    parser.add_argument('--work', type=Path, default=Path('/tmp/reff-mutation'),
                        help='work folder (its copies are replaced)')
    parser.add_argument('--revision', default='HEAD',
                        help='the commit whose code and tests are mutated and run (default HEAD; '
                        '"worktree": the working tree as it is)')
    parser.add_argument('--report', action='store_true',
                        help='only report the results already in the work folder')
    arguments = parser.parse_args(argv)
    unknown = sorted(set(arguments.targets) - set(known))
    if unknown:
        parser.error(f'unknown targets {", ".join(unknown)}; the targets are {", ".join(known)}')
    work = arguments.work.resolve()
    if REPO in (work, *work.parents):
        parser.error('the work folder must lie outside the repository')
    chosen = arguments.targets or list(known)
    summary_path = work / 'summary.json'
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    if not arguments.report:
        (work / 'logs').mkdir(parents=True, exist_ok=True)
        base = prepare_base(work, None if arguments.revision == 'worktree'
                            else arguments.revision)
        for name in chosen:
            summary[name] = run_target(work, base, name, known[name])
            summary_path.write_text(json.dumps(summary, indent=1))
            print(f'{name}: mutmut exited {summary[name]["mutmut_exit"]} after '
                  f'{summary[name]["seconds"]:.0f} s', flush=True)
    rows = report(work, {name: summary[name] for name in chosen if name in summary},
                  show=True)
    summary_path.write_text(json.dumps(summary, indent=1))
    print(f'\n{"target":<28} {"killed":>7} {"survived":>9} {"timeout":>8} {"total":>6} '
          f'{"score":>7} {"seconds":>8}')
    for name, killed, survived, timeout, total, seconds in rows:
        score = 100.0 * (killed + timeout) / total if total else float('nan')
        print(f'{name:<28} {killed:>7} {survived:>9} {timeout:>8} {total:>6} {score:>6.1f}% '
              f'{seconds:>8.0f}')
    print(f'score: (killed + timeout) / total; every status per target is in {summary_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
