"""Output folders the project writes, replaced only with --force and only when the
project wrote them: a rosbag2 bag (metadata.yaml with rosbag2_bagfile_information), or a
folder that carries the project's marker file. The old output is moved aside first and
deleted only once the new one is complete; on a failure it is put back. With ``beside``, the
new folder is built beside the old one instead, which stays where it is, untouched, until
the new one is complete and takes its place: a run killed in the middle leaves it as it was. A run holds an
exclusive lock on its output (a lock file beside it) from before anything is moved until it
ends, so a second run on the same output is refused before it touches anything."""

import fcntl
import os
import shutil
from pathlib import Path

import yaml

from phev_core.errors import InputError, WriteError

MARKER = '.phev_output'


def is_bag(path):
    metadata = Path(path) / 'metadata.yaml'
    try:
        return metadata.is_file() and 'rosbag2_bagfile_information' in (yaml.safe_load(metadata.read_text()) or {})
    except (OSError, yaml.YAMLError, TypeError):
        return False


def written_by_project(path, kind):
    path = Path(path)
    if kind == 'bag':
        return is_bag(path)
    return (path / MARKER).is_file() or (path.is_dir() and not any(path.iterdir()))


class ReplacedOutput:
    """``with ReplacedOutput(path, force, kind, tool):`` around writing ``path``.

    kind 'bag': a rosbag2 directory; kind 'folder': an output folder, marked with MARKER
    (written on entry). Refuses (InputError, nothing touched) an existing path without
    ``force``, or one the project did not write. On success the moved-aside old output is
    deleted; on InputError the new, partial output is removed and the old one restored;
    on any other exit (Ctrl-C) both are kept and ``aside`` says where the old one is.

    ``beside`` (kind 'folder'): an existing output stays at ``path`` while the new one is
    written into ``target``, .<name>.building-<pid> beside it, which replaces it on success
    (the old one is then deleted); on InputError the new one is removed; on any other exit
    the old one stays and ``interrupted()`` moves the new one to <name>.interrupted. Without
    an existing output ``target`` is ``path`` itself."""

    def __init__(self, path, force, kind='folder', tool='', beside=False):
        self.path, self.force, self.kind, self.tool = Path(path).absolute(), force, kind, tool
        self.beside = beside and kind == 'folder'
        self.aside = None
        self.target = self.path          # where the new output is written
        self.building = False            # target is beside an old output that it is to replace
        self.lock = None

    def __enter__(self):
        here = Path.cwd().resolve()
        if self.path.resolve() == here or self.path.resolve() in here.parents:
            raise InputError(self.path, 'output', str(self.path),
                             "is the current folder or holds it, which a run never replaces; name a folder inside "
                             "it (e.g. ./out)")
        self._take_lock()
        try:
            return self._replace()
        except BaseException:
            self._release_lock()
            raise

    def _take_lock(self):
        """Lock the output against a second run: an flock on .<name>.lock beside it, which
        the kernel drops when the process ends, however it ends. The file is removed on
        release; a lock taken on a file that was removed meanwhile is taken again."""
        path = self.path
        lock_path = path.with_name(f'.{path.name}.lock')
        while True:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                lock = open(lock_path, 'a+')
            except OSError as error:
                raise InputError(path, 'output', str(path), f"cannot be locked ({lock_path}: "
                                                            f"{error.strerror or error})") from None
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                lock.seek(0)
                holder = lock.read().strip() or 'another process'
                lock.close()
                raise InputError(path, 'output', str(path), f"is being written by another run ({holder}); wait "
                                                            "for it to end or choose another output") from None
            try:
                same = os.fstat(lock.fileno()).st_ino == os.stat(lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            lock.close()                 # the holder removed it between our open and flock
        lock.truncate(0)
        lock.write(f"pid {os.getpid()}{f', {self.tool}' if self.tool else ''}\n")
        lock.flush()
        self.lock, self.lock_path = lock, lock_path

    def _release_lock(self):
        if self.lock is not None:
            self.lock_path.unlink(missing_ok=True)     # before the flock drops: no one waits on a removed file
            self.lock.close()
            self.lock = None

    def _replace(self):
        path = self.path
        if path.exists() or path.is_symlink():
            if not self.force:
                raise InputError(path, 'output', str(path), 'exists already; use --force to replace it')
            if not path.is_dir() or not written_by_project(path, self.kind):
                what = 'a rosbag2 bag' if self.kind == 'bag' else f'an output folder of {self.tool or "this project"}'
                raise InputError(path, 'output', str(path), f"is not {what}; --force replaces only what the project "
                                                            "wrote, so it is left as it is")
            if self.beside:
                self.target = path.with_name(f'.{path.name}.building-{os.getpid()}')
                shutil.rmtree(self.target, ignore_errors=True)
                self.building = True
                return self._create(self.target)
            self.aside = path.with_name(f'.{path.name}.replaced-{os.getpid()}')
            try:
                os.replace(path, self.aside)
            except OSError as error:
                raise InputError(path, 'output', str(path), f"cannot be moved aside: {error.strerror}") from None
        if self.kind == 'folder':
            return self._create(path)
        return self

    def _create(self, folder):
        try:
            folder.mkdir(parents=True)
            (folder / MARKER).write_text(f'written by {self.tool}\n')
        except OSError as error:
            self._restore()
            if folder != self.path:
                shutil.rmtree(folder, ignore_errors=True)
            raise InputError(self.path, 'output', str(self.path),
                             f"cannot be created: {error.strerror or error}") from None
        return self

    def _swap_in(self):
        """The complete new output (built beside) takes the old one's place."""
        old = self.path.with_name(f'.{self.path.name}.replaced-{os.getpid()}')
        os.replace(self.path, old)
        os.replace(self.target, self.path)
        shutil.rmtree(old, ignore_errors=True)
        self.target, self.building = self.path, False

    def interrupted(self):
        """After a stop (Ctrl-C, SIGTERM): where the stopped run's output is. Built beside an
        old output, it is moved to <name>.interrupted (<name>.interrupted-<pid> if that
        exists) and the old output stays as it was; otherwise it is ``path``."""
        if not self.building:
            return self.target
        kept = self.path.with_name(f'{self.path.name}.interrupted')
        if kept.exists() or kept.is_symlink():
            kept = self.path.with_name(f'{self.path.name}.interrupted-{os.getpid()}')
        os.replace(self.target, kept)
        self.target, self.building = kept, False
        return kept

    def keep_old(self):
        """Keep the moved-aside old output whatever happens next; returns where it is (or None)."""
        kept, self.aside = self.aside, None
        return kept

    def _restore(self):
        if self.aside is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            os.replace(self.aside, self.path)
            self.aside = None

    def __exit__(self, kind, error, traceback):
        try:
            if kind is None:
                if self.building:
                    self._swap_in()
                if self.aside is not None:
                    shutil.rmtree(self.aside, ignore_errors=True)
                    self.aside = None
            elif issubclass(kind, InputError):
                if self.building:
                    shutil.rmtree(self.target, ignore_errors=True)
                elif self.kind == 'folder' or self.aside is not None:
                    shutil.rmtree(self.path, ignore_errors=True)
                self._restore()
            elif self.building:
                self.interrupted()
        finally:
            self._release_lock()
        return False


def check_free_space(path, needed_bytes, what):
    """Refuse (InputError) before any work when the disk holding ``path`` (or its nearest
    existing parent) has less than ``needed_bytes`` free for ``what``."""
    folder = Path(path)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return                           # no figure to check against: the writers still report a full disk
    if free < needed_bytes:
        raise InputError(path, 'out', str(path), f"needs about {needed_bytes / 1e6:.1f} MB for {what}, its disk has "
                                                 f"{free / 1e6:.1f} MB free")


def write_atomically(path, write):
    """Write the file ``path`` by ``write(temporary path)`` beside it, then move it into place:
    a write that fails (a full disk) leaves the file as it was, or none, never empty or cut.
    The failure is a WriteError naming the file."""
    path = Path(path)
    temporary = path.with_name(f'.{path.name}.writing-{os.getpid()}')
    try:
        write(temporary)
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise WriteError(path, 'file', str(path), f"cannot be written: {error.strerror or error}") from None
