"""
Where Numba caches the compiled kernels: a directory keyed to the sources of every kernel.

Numba's own cache (``cache=True``, beside the sources by default) checks only the file
that holds the function: when ``_reward_step`` (effective_resistance_reward.py) inlines a
kernel from graph_kernels.py or intrinsic_reward.py and one of those changes, the old
machine code goes on running. :func:`configure`, called by the ``reff_reward`` and
``reff_sim`` package ``__init__`` before any kernel module is imported, points Numba's
cache at ``<root>/<key>`` instead, where the key hashes the bytes of every ``.py`` file
of both packages (a kernel in one may call one in the other; globals frozen into a
kernel may come from any module) together with the Python, Numba and llvmlite versions.
Any edit gives a new, empty directory, so nothing compiled from other sources is ever
loaded; an unchanged tree finds its kernels again.

The root is ``$NUMBA_CACHE_DIR`` when the user set it, else
``${XDG_CACHE_HOME:-~/.cache}/reff/numba``, else (neither writable) a per-user folder
under the temporary directory, so installed read-only packages (colcon install,
site-packages) cache too. Key directories under a root that have not been used for
:data:`PRUNE_AFTER_DAYS` days are removed (each is about 2 MB); only names of the key's
form are touched.

The choice is exported in ``NUMBA_CACHE_DIR`` (Numba reads it when a ``cache=True``
function is decorated), with a copy in ``REFF_KERNEL_CACHE_DIR`` so that a child process
that inherits both knows the directory was ours and keys its own sources under the same
root rather than nesting a key in a key.
"""

from collections.abc import Mapping
import hashlib
import importlib.util
import os
import re
import sys
import time

KERNEL_PACKAGES = ('reff_reward', 'reff_sim')
"""Packages holding ``@numba.njit(cache=True)`` kernels; all their sources make the key."""
MARKER = 'REFF_KERNEL_CACHE_DIR'
"""Environment variable naming the directory :func:`configure` chose (for child processes)."""
PRUNE_AFTER_DAYS = 30
"""Sibling key directories unused for this long are removed."""
KEY_LENGTH = 20
"""Hex digits of the key (SHA-256, truncated)."""

_KEY_NAME = re.compile(f'^[0-9a-f]{{{KEY_LENGTH}}}$')
_chosen: str | None = None


def package_dirs() -> list[str]:
    """Return the folders of the kernel packages that can be imported, without importing them."""
    dirs = []
    for name in KERNEL_PACKAGES:
        if name == __package__:
            dirs.append(os.path.dirname(os.path.abspath(__file__)))
            continue
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations:
            dirs.extend(os.path.abspath(d) for d in spec.submodule_search_locations)
    return dirs


def _toolchain() -> bytes:
    """Return what identifies the compiler: Python's version and Numba's and llvmlite's."""
    parts = [sys.version.encode(), str(sys.implementation.cache_tag).encode()]
    for name in ('numba', 'llvmlite'):
        # Their versioneer files name the version; importlib.metadata would cost ~30 ms.
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        origin = spec.origin if spec is not None and spec.origin else ''
        parts.append(f'{name}:{origin}'.encode())
        try:
            with open(os.path.join(os.path.dirname(origin), '_version.py'), 'rb') as f:
                parts.append(f.read())
        except OSError:
            pass
    return b'\0'.join(parts)


def source_key(dirs: list[str] | None = None) -> str:
    """Return the key of the kernel sources in ``dirs`` (the kernel packages by default).

    Every ``.py`` file directly in each folder counts, by name and content, in sorted order.
    """
    digest = hashlib.sha256(_toolchain())
    for directory in package_dirs() if dirs is None else dirs:
        digest.update(b'\0dir\0' + os.path.basename(directory).encode())
        try:
            names = sorted(e.name for e in os.scandir(directory)
                           if e.name.endswith('.py') and e.is_file())
        except OSError:
            continue
        for name in names:
            with open(os.path.join(directory, name), 'rb') as f:
                data = f.read()
            digest.update(b'\0file\0%s\0%d\0' % (name.encode(), len(data)))
            digest.update(data)
    return digest.hexdigest()[:KEY_LENGTH]


def cache_root(environ: Mapping[str, str] | None = None) -> str:
    """Return the folder that holds the key directories, as :func:`configure` picks it."""
    environ = os.environ if environ is None else environ
    user = environ.get('NUMBA_CACHE_DIR', '')
    if user and user == environ.get(MARKER):
        # Inherited from a parent that ran configure(): its root, not a root of its own.
        return os.path.dirname(user)
    if user:
        return user
    base = environ.get('XDG_CACHE_HOME', '')
    if not os.path.isabs(base):
        base = os.path.join(os.path.expanduser('~'), '.cache')
    return os.path.join(base, 'reff', 'numba')


def _fallback_root() -> str:
    import tempfile  # Rarely needed: imported here to keep the package's import cheap.

    uid = os.getuid() if hasattr(os, 'getuid') else 'user'
    return os.path.join(tempfile.gettempdir(), f'reff-numba-{uid}')


def _usable(directory: str) -> bool:
    try:
        os.makedirs(directory, exist_ok=True)
    except OSError:
        return False
    return os.access(directory, os.W_OK | os.X_OK)


def prune(root: str, keep: str, max_age_days: float = PRUNE_AFTER_DAYS) -> list[str]:
    """Remove key directories under ``root`` unused for ``max_age_days``, except ``keep``.

    Only entries whose names have the key's form are looked at. Returns those removed.
    """
    removed = []
    cutoff = time.time() - max_age_days * 86400.0
    try:
        entries = list(os.scandir(root))
    except OSError:
        return removed
    for entry in entries:
        if entry.name == keep or not _KEY_NAME.match(entry.name):
            continue
        try:
            if not entry.is_dir(follow_symlinks=False) or entry.stat().st_mtime >= cutoff:
                continue
        except OSError:
            continue
        import shutil  # Rarely needed: imported here to keep the package's import cheap.

        shutil.rmtree(entry.path, ignore_errors=True)
        removed.append(entry.path)
    return removed


def configure() -> str:
    """Point Numba's cache at the key directory of the current sources; return it.

    Must run before any ``cache=True`` kernel is decorated (the packages' ``__init__`` call
    it first). Idempotent: later calls return the first answer.
    """
    global _chosen
    if _chosen is not None:
        return _chosen
    key = source_key()
    root = cache_root()
    directory = os.path.join(root, key)
    if not _usable(directory):
        root = _fallback_root()
        directory = os.path.join(root, key)
        _usable(directory)
    try:
        # The directory's mtime says when it was last used (Numba's loads do not touch it).
        os.utime(directory)
    except OSError:
        pass
    prune(root, key)
    os.environ['NUMBA_CACHE_DIR'] = directory
    os.environ[MARKER] = directory
    config = sys.modules.get('numba.core.config')
    if config is not None:
        # Numba was imported first: its config re-reads the environment only when compiling.
        config.CACHE_DIR = directory
    _chosen = directory
    return directory
