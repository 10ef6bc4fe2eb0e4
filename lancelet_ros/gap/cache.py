"""The calibration cache: a nominal model calibrated on reference trials is computed once.

    doc, info, hit = calibrate_cached('haizhe.yaml', refs, 'config/trials/haizhe.yaml', jobs=2)

The key is a SHA-256 of what the calibration depends on: the vehicle file's bytes, the column
map file's bytes, each reference file's bytes (as a set: order and names do not matter), the
package version, the source of the calibration function's module and that of the diagnosis
and identification it runs (every module of lancelet_ros.gap and lancelet_ros.ident: an
edited calibration or diagnosis is not served stale). The entry is a YAML file
`<cache dir>/calibration/<key>.yaml` holding the calibrated vehicle document and the
calibration's info. The cache folder is
`$LANCELET_CACHE_DIR`, else `$XDG_CACHE_HOME/lancelet_ros`, else `~/.cache/lancelet_ros`.
"""
from __future__ import annotations

import hashlib
import inspect
import os
import tempfile
from collections.abc import Callable, Sequence
from typing import Any

import yaml

from lancelet_ros import __version__
from lancelet_ros.gap.batch import plain

CACHE_VERSION = 1       # bump when the cache file's layout changes

# calibrate(vehicle, reference_paths, column_map, jobs) -> (calibrated vehicle doc, info)
CalibrateFn = Callable[[str, list, Any, int], tuple]


def cache_dir() -> str:
    """The folder of lancelet_ros's caches (see the module docstring)."""
    env = os.environ.get('LANCELET_CACHE_DIR')
    if env:
        return env
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return os.path.join(base, 'lancelet_ros')


def _file_digest(path: str) -> str:
    h = hashlib.sha256()
    try:
        with open(path, 'rb') as f:
            for block in iter(lambda: f.read(1 << 20), b''):
                h.update(block)
    except FileNotFoundError:
        raise FileNotFoundError(f'calibration input not found: {path}') from None
    return h.hexdigest()


def _resolve(fn: CalibrateFn | None) -> CalibrateFn:
    if fn is not None:
        return fn
    from lancelet_ros.gap.calibrate import calibrate
    return calibrate


def _code_digest(fn: CalibrateFn) -> str:
    try:
        source = inspect.getsourcefile(inspect.unwrap(fn)) or ''
    except TypeError:                 # a callable object: its class's module
        source = inspect.getsourcefile(type(fn)) or ''
    return _file_digest(source) if source and os.path.isfile(source) else 'unknown'


def _diagnosis_digest() -> str:
    """Digest of the sources of lancelet_ros.gap and lancelet_ros.ident (what a reference
    trial's check runs through)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    h = hashlib.sha256()
    for pkg in ('gap', 'ident'):
        folder = os.path.join(root, pkg)
        for name in sorted(os.listdir(folder)):
            if name.endswith('.py'):
                h.update(name.encode() + _file_digest(os.path.join(folder, name)).encode())
    return h.hexdigest()


def cache_key(vehicle: str, references: Sequence[str], column_map: str | None,
              fn: CalibrateFn | None = None) -> str:
    """The hex SHA-256 naming a calibration (see the module docstring)."""
    h = hashlib.sha256()
    parts = [f'lancelet_ros {__version__}', f'cache {CACHE_VERSION}',
             'code ' + _code_digest(_resolve(fn)), 'diagnosis ' + _diagnosis_digest(),
             'vehicle ' + _file_digest(vehicle),
             'map ' + (_file_digest(column_map) if column_map else 'none')]
    parts += sorted('reference ' + _file_digest(p) for p in references)
    for part in parts:
        h.update(part.encode() + b'\n')
    return h.hexdigest()


def cache_file(vehicle: str, references: Sequence[str], column_map: str | None,
               fn: CalibrateFn | None = None) -> str:
    """Where the calibration of these inputs is (or would be) cached."""
    key = cache_key(vehicle, references, column_map, fn)
    return os.path.join(cache_dir(), 'calibration', f'{key}.yaml')


def _load(path: str) -> tuple[dict, dict] | None:
    try:
        with open(path) as f:
            entry = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return None                     # missing or damaged: calibrate again
    if not isinstance(entry, dict) or not isinstance(entry.get('calibration'), dict):
        return None
    return entry['calibration'], entry.get('info') or {}


def _store(path: str, entry: dict) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix='.tmp')
    try:
        with os.fdopen(fd, 'w') as f:
            yaml.safe_dump(entry, f, sort_keys=False)
        os.replace(tmp, path)           # whole or not at all, also with two runs at once
    except BaseException:
        os.unlink(tmp)
        raise


def calibrate_cached(vehicle: str, references: Sequence[str], column_map: str | None = None,
                     jobs: int = 1, fn: CalibrateFn | None = None,
                     refresh: bool = False) -> tuple[dict, dict, str | None]:
    """(calibrated vehicle doc, info, cache file it came from or None when computed now).

    Calls `fn` (default gap.calibrate.calibrate) only when no cache entry of the same inputs
    exists (or `refresh`), and stores its result.
    """
    references = list(references)
    path = cache_file(vehicle, references, column_map, fn)
    hit = None if refresh else _load(path)
    if hit is not None:
        return hit[0], hit[1], path
    doc, info = _resolve(fn)(vehicle, references, column_map, jobs)
    doc, info = plain(doc), plain(info or {})
    _store(path, {'inputs': {'vehicle': os.path.abspath(vehicle),
                             'references': [os.path.abspath(p) for p in references],
                             'column_map': os.path.abspath(column_map) if column_map else None},
                  'info': info, 'calibration': doc})
    return doc, info, None
