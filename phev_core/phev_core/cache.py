"""A content-addressed cache of the comparison's expensive results (plans, calibrations,
hindsight bounds, constant-lambda oracles): a result is reused only where every input it
depends on is the same.

An entry's key is the SHA-256 of a canonical description of its inputs: the trip bags by
the bytes of their files, the vehicle as loaded (its maps included), the scenario's
numbers, the settings, and the code that computes it (``code_fingerprint``: the bytes of
the packages' modules, maps and configuration). An entry is a folder
<root>/<kind>/<key>/ holding the result's files and entry.json (what it was computed
from, each file's SHA-256, the log lines that announced it). It is written beside its
final name and renamed into place, so two runs sharing a cache never see half an entry;
an entry whose files do not match their hashes is dropped with one warning line and
recomputed, never used.
"""

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import time
import uuid
from pathlib import Path

import numpy as np

ENTRY_FILE = 'entry.json'
# The environment variable that moves the default cache folder.
CACHE_ENV = 'PHEV_CACHE_DIR'
# The packages whose code computes what is cached.
COMPUTING_PACKAGES = ('phev_core', 'phev_planner', 'phev_ecms', 'phev_plant_sim', 'phev_comparison')


def default_cache_dir():
    """$PHEV_CACHE_DIR, else $XDG_CACHE_HOME/phev, else ~/.cache/phev."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    return Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache') / 'phev'


def _feed(digest, value):
    """Feed ``value`` into ``digest`` unambiguously: each item tagged with its type (1 and
    1.0 and '1' differ), floats by their exact bits, arrays by dtype, shape and bytes."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        digest.update(f'D{type(value).__name__}:'.encode())
        _feed(digest, {field.name: getattr(value, field.name) for field in dataclasses.fields(value)})
    elif isinstance(value, dict):
        digest.update(f'M{len(value)}:'.encode())
        for key in sorted(value, key=str):
            _feed(digest, str(key))
            _feed(digest, value[key])
    elif isinstance(value, (list, tuple)):
        digest.update(f'L{len(value)}:'.encode())
        for item in value:
            _feed(digest, item)
    elif isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        digest.update(f'A{array.dtype.str}{array.shape}:'.encode())
        digest.update(array.tobytes())
    elif isinstance(value, (bool, np.bool_)):
        digest.update(b'T' if value else b'F')
    elif isinstance(value, (int, np.integer)):
        digest.update(f'I{int(value)};'.encode())
    elif isinstance(value, (float, np.floating)):
        digest.update(f'R{float(value).hex()};'.encode())
    elif value is None:
        digest.update(b'N')
    elif isinstance(value, (str, Path)):
        text = str(value).encode()
        digest.update(f'S{len(text)}:'.encode() + text)
    elif isinstance(value, bytes):
        digest.update(f'B{len(value)}:'.encode() + value)
    else:
        raise TypeError(f"cache key: cannot describe a {type(value).__name__}")


def fingerprint(value):
    """The SHA-256 (hex) of a canonical description of ``value`` (dicts, lists, numbers,
    strings, numpy arrays, dataclasses of those)."""
    digest = hashlib.sha256()
    _feed(digest, value)
    return digest.hexdigest()


def _file_sha256(path):
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def files_fingerprint(root, skip=()):
    """The SHA-256 of the files under ``root`` (a file or a folder: every file by its
    relative path and bytes), leaving out __pycache__ and the relative paths in ``skip``
    (folders or files)."""
    root = Path(root)
    if root.is_file():
        return _file_sha256(root)
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob('*') if p.is_file()):
        relative = path.relative_to(root)
        if '__pycache__' in relative.parts or any(relative == Path(s) or Path(s) in relative.parents for s in skip):
            continue
        _feed(digest, relative.as_posix())
        digest.update(_file_sha256(path).encode())
    return digest.hexdigest()


_CODE = {}


def code_fingerprint():
    """The SHA-256 of the code that computes what is cached: the files of the
    COMPUTING_PACKAGES' modules (their maps included) and their config folders. The
    command-line front ends and the report read results and never produce one, so they are
    left out: a change to a report's wording keeps the cache."""
    if 'code' not in _CODE:
        import importlib.util

        parts = {}
        for package in COMPUTING_PACKAGES:
            spec = importlib.util.find_spec(package)
            for location in spec.submodule_search_locations or ():
                parts[f'{package}:module'] = files_fingerprint(location, skip=('cli', 'report', 'recorder.py'))
            config = _share_config(package)
            if config is not None:
                parts[f'{package}:config'] = files_fingerprint(config)
        _CODE['code'] = fingerprint(parts)
    return _CODE['code']


def _share_config(package):
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        folder = Path(get_package_share_directory(package)) / 'config'
    except PackageNotFoundError:
        return None
    return folder if folder.is_dir() else None


def bag_fingerprint(bag_dir):
    """A trip bag by the bytes of its files (metadata.yaml and the MCAP)."""
    return files_fingerprint(bag_dir)


class Cache:
    """The cache folder ``root`` (None: no cache, every lookup misses and nothing is
    stored). ``log`` gets the one-line warnings; ``hits`` and ``misses`` count lookups by
    kind for the summary line."""

    def __init__(self, root, log=None):
        self.root = Path(root) if root is not None else None
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.hits, self.misses = {}, {}

    @property
    def enabled(self):
        return self.root is not None

    def key(self, kind, inputs):
        """The entry key of a ``kind`` computed from ``inputs`` by the current code (None with
        no cache: ``lookup`` and ``store`` then do nothing)."""
        if not self.enabled:
            return None
        return fingerprint({'kind': kind, 'code': code_fingerprint(), 'inputs': inputs})

    def lookup(self, kind, key):
        """The entry folder of ``key`` and its entry.json as a dict, or None (counted as a
        miss). An entry that is unreadable or whose files do not match is removed with one
        warning line."""
        if not self.enabled or key is None:
            return None
        folder = self.root / kind / key
        if not folder.is_dir():
            self.misses[kind] = self.misses.get(kind, 0) + 1
            return None
        try:
            entry = json.loads((folder / ENTRY_FILE).read_text())
            files = entry['files']
            broken = [name for name, sha in files.items() if not (folder / name).is_file()
                      or _file_sha256(folder / name) != sha]
            if broken:
                raise ValueError(f"{broken[0]} does not match its hash")
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
            self.log(f"cache: warning: the {kind} entry {folder} is damaged ({type(error).__name__}: {error}); "
                     f"it is recomputed")
            self._remove(folder)
            self.misses[kind] = self.misses.get(kind, 0) + 1
            return None
        self.hits[kind] = self.hits.get(kind, 0) + 1
        return folder, entry

    def store(self, kind, key, files, description=None, log_lines=()):
        """Store the files ``files`` ({name in the entry: source path}, a source folder
        copied whole) as the entry ``key``; returns its folder, or None when the cache is
        off or cannot be written (one warning line: the result stands, only its reuse is
        lost). A concurrent store of the same key keeps the first complete one."""
        if not self.enabled or key is None:
            return None
        final = self.root / kind / key
        temporary = self.root / kind / f'.{key}.writing-{os.getpid()}-{uuid.uuid4().hex[:8]}'
        try:
            temporary.mkdir(parents=True)
            for name, source in files.items():
                target = temporary / name
                target.parent.mkdir(parents=True, exist_ok=True)
                if Path(source).is_dir():
                    shutil.copytree(source, target)
                else:
                    shutil.copyfile(source, target)
            hashes = {path.relative_to(temporary).as_posix(): _file_sha256(path)
                      for path in sorted(temporary.rglob('*')) if path.is_file()}
            entry = {'kind': kind, 'key': key, 'created': time.strftime('%Y-%m-%dT%H:%M:%S%z'),
                     'inputs': description or {}, 'log': list(log_lines), 'files': hashes}
            (temporary / ENTRY_FILE).write_text(json.dumps(entry, indent=1))
            try:
                os.rename(temporary, final)
            except OSError:
                if not final.is_dir():
                    raise
                self._remove(temporary)          # another run stored it first
            return final
        except OSError as error:
            self.log(f"cache: warning: cannot store the {kind} entry in {final} ({error.strerror or error}); "
                     f"the result is used, not kept")
            self._remove(temporary)
            return None

    @staticmethod
    def restore(folder, names, target_dir):
        """Copy the entry files or folders ``names`` ({name in the entry: target relative to
        target_dir}) out of the entry ``folder``."""
        for name, target in names.items():
            source, destination = Path(folder) / name, Path(target_dir) / target
            destination.parent.mkdir(parents=True, exist_ok=True)
            if source.is_dir():
                if destination.exists():
                    shutil.rmtree(destination)
                shutil.copytree(source, destination)
            else:
                shutil.copyfile(source, destination)

    def summary(self):
        """One line: what was reused and what computed, or '' when nothing was looked up."""
        kinds = sorted(set(self.hits) | set(self.misses))
        if not self.enabled or not kinds:
            return ''
        counts = ', '.join(f"{kind} {self.hits.get(kind, 0)} of {self.hits.get(kind, 0) + self.misses.get(kind, 0)}"
                           for kind in kinds)
        return f"cache {self.root}: reused {counts} (--no-cache recomputes them; delete the folder to clear it)"

    @staticmethod
    def _remove(folder):
        shutil.rmtree(folder, ignore_errors=True)
