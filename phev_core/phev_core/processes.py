"""Process lifetime for the project's front ends and their workers: a worker ends with the
process that started it, and SIGTERM stops a command the way Ctrl-C does."""

import signal
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager


def die_with_parent():
    """Linux: SIGTERM this process when its parent dies, even by SIGKILL, so that no worker
    (a commute's run or yardstick process, a node a test started) outlives it to hold memory
    or answer the next run's plant on the same domain."""
    import ctypes

    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)     # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def worker_initializer():
    """For a worker pool: Ctrl-C (SIGINT to the whole process group) is left to the parent,
    which ends its workers, and the worker dies with its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()


class TerminatedAsInterrupt:
    """``with TerminatedAsInterrupt() as stop:`` SIGTERM raises KeyboardInterrupt like Ctrl-C
    does (a command's clean-up then runs for both); ``stop.signum`` says which signal it was,
    ``stop.requested`` whether one came (an error raised after it, such as numba's when Ctrl-C
    cut a compilation short, is part of the stop), and ``stop.exit_code`` is the shell's
    128 + signal number. Nested (a command's and its engine's), the signal is noted on every
    enclosing one too."""

    def __init__(self):
        self.signum, self.requested, self.previous, self.previous_interrupt = signal.SIGINT, False, None, None

    def _note(self, signum):
        self.signum, self.requested = signum, True
        for previous in (self.previous, self.previous_interrupt):
            outer = getattr(previous, '__self__', None)
            if isinstance(outer, TerminatedAsInterrupt):
                outer._note(signum)
                break

    def _raise(self, signum, frame):
        self._note(signum)
        raise KeyboardInterrupt

    def __enter__(self):
        self.previous = signal.signal(signal.SIGTERM, self._raise)
        current = signal.getsignal(signal.SIGINT)
        # Ctrl-C keeps raising KeyboardInterrupt, now noted; an ignored SIGINT stays ignored
        if current is signal.default_int_handler or isinstance(getattr(current, '__self__', None),
                                                                TerminatedAsInterrupt):
            self.previous_interrupt = signal.signal(signal.SIGINT, self._raise)
        self.previous_unraisable, sys.unraisablehook = sys.unraisablehook, self._unraisable
        return self

    def _unraisable(self, unraisable):
        # Ctrl-C that lands in a callback (numba's compiler calls back into Python) is the
        # command's to report, not an 'Exception ignored' traceback
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            self.previous_unraisable(unraisable)

    def __exit__(self, *exc):
        # a handler installed from C (Ray's, say) reads back as None: Python's default then
        signal.signal(signal.SIGTERM, signal.SIG_DFL if self.previous is None else self.previous)
        sys.unraisablehook = self.previous_unraisable
        if self.previous_interrupt is not None:
            signal.signal(signal.SIGINT, self.previous_interrupt)
        return False

    @property
    def exit_code(self):
        return 128 + int(self.signum)


# Work on threads cannot be interrupted: Ctrl-C reaches the main thread only, and a thread
# pool's exit waits for every queued job (a calibration's oracles ran on for a minute after
# Ctrl-C). ``stopping`` is set while a pool unwinds; ``check_stopping`` at the start of a unit
# of work (a drive of the library engine) ends the jobs of all pools within one unit.
_stopping = threading.Event()


class Stopped(KeyboardInterrupt):
    """A job on a worker thread given up because the command is stopping."""


def check_stopping():
    """Raise Stopped when a pool of this process is unwinding (``worker_threads``)."""
    if _stopping.is_set():
        raise Stopped('stopping')


@contextmanager
def worker_threads(jobs):
    """``with worker_threads(jobs) as pool:`` a ThreadPoolExecutor whose exit on an exception
    (Ctrl-C, SIGTERM through TerminatedAsInterrupt, an error) drops the queued jobs and stops
    the running ones at their next ``check_stopping`` instead of waiting for all of them."""
    pool = ThreadPoolExecutor(max_workers=max(1, jobs))
    try:
        yield pool
    except BaseException:
        _stopping.set()
        try:
            pool.shutdown(wait=True, cancel_futures=True)
        finally:
            _stopping.clear()
        raise
    pool.shutdown(wait=True)
