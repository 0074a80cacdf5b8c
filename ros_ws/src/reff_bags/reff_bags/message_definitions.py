"""
The schema text and type hash of a ROS 2 message type, as rosbag2 stores them in MCAP.

rosbag2 writes a channel's schema as the type's ``.msg`` text followed by every
type it depends on (recursively, each once), each after a line of 80 ``=`` and a
line ``MSG: pkg/Type``; readers such as Foxglove, ``mcap_ros2`` and ``rosbags``
decode messages from that text alone. The ``.msg`` and ``.json`` files come from
the ``share/<pkg>/msg/`` folders of the installed interface packages (the pip
wheels put them under the environment's ``share``; a ROS install lists its
prefixes in ``AMENT_PREFIX_PATH``). No rclpy is needed.
"""

from functools import lru_cache
import importlib
import json
import os
from pathlib import Path
import re
import sys

SEPARATOR = '=' * 80
PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$')


def split_type_name(type_name: str) -> tuple[str, str]:
    """Return ``(package, Type)`` of ``pkg/msg/Type`` or ``pkg/Type``; ValueError otherwise."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f'not a ROS 2 message type name: {type_name!r} (expected pkg/msg/Type)')
    return match.group(1), match.group(2)


def share_folders() -> list[Path]:
    """Return the ``share`` folders searched for interface files, in lookup order."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    folders = []
    for prefix in prefixes:
        folder = Path(prefix) / 'share'
        if folder.is_dir() and folder not in folders:
            folders.append(folder)
    return folders


def _interface_file(package: str, name: str, suffix: str) -> Path | None:
    for share in share_folders():
        path = share / package / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    return None


def _dependencies(package: str, text: str) -> list[str]:
    """Return the ``pkg/Type`` names of the non-primitive fields of one .msg text."""
    found = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        # Constants and default values exist only for primitive types, so the
        # first token alone says whether a line names another message.
        field_type = line.split()[0]
        base = re.sub(r'\[.*\]$', '', field_type)
        base = re.sub(r'<=\d+$', '', base)
        if base in PRIMITIVES:
            continue
        if '/' not in base:
            base = f'{package}/{base}'
        pkg, name = split_type_name(base)
        found.append(f'{pkg}/{name}')
    return found


@lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Return the full rosbag2 schema text of ``type_name``; ValueError if not installed."""
    package, name = split_type_name(type_name)
    path = _interface_file(package, name, '.msg')
    if path is None:
        raise ValueError(f'no {package}/msg/{name}.msg under '
                         f'{", ".join(map(str, share_folders())) or "any share folder"}; '
                         'is the interface package installed (or AMENT_PREFIX_PATH set)?')
    text = path.read_text(encoding='utf-8')
    parts = [text.rstrip('\n')]
    seen = {f'{package}/{name}'}
    pending = _dependencies(package, text)
    while pending:
        dependency = pending.pop(0)
        if dependency in seen:
            continue
        seen.add(dependency)
        dep_package, dep_name = split_type_name(dependency)
        dep_path = _interface_file(dep_package, dep_name, '.msg')
        if dep_path is None:
            raise ValueError(f'{type_name} needs {dependency}, which is not installed')
        dep_text = dep_path.read_text(encoding='utf-8')
        parts.append(f'{SEPARATOR}\nMSG: {dependency}\n{dep_text.rstrip(chr(10))}')
        pending.extend(_dependencies(dep_package, dep_text))
    return '\n'.join(parts) + '\n'


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """Return the ``RIHS01_...`` type description hash, or '' when it is not installed."""
    package, name = split_type_name(type_name)
    path = _interface_file(package, name, '.json')
    if path is None:
        return ''
    with open(path, encoding='utf-8') as stream:
        description = json.load(stream)
    full = f'{package}/msg/{name}'
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full:
            return str(entry.get('hash_string', ''))
    return ''


def full_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type``."""
    package, name = split_type_name(type_name)
    return f'{package}/msg/{name}'


def message_class(type_name: str) -> type:
    """Return the Python class of ``pkg/msg/Type`` (ImportError if it is not installed)."""
    package, name = split_type_name(type_name)
    return getattr(importlib.import_module(f'{package}.msg'), name)
