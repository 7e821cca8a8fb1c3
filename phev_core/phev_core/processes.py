"""Process lifetime for the project's front ends and their workers: a worker ends with the
process that started it, and SIGTERM stops a command the way Ctrl-C does."""

import signal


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
    does (a command's clean-up then runs for both); ``stop.signum`` says which signal it was
    and ``stop.exit_code`` is the shell's 128 + signal number. Nested (a command's and its
    engine's), the signal is noted on every enclosing one too."""

    def __init__(self):
        self.signum, self.previous = signal.SIGINT, None

    def _note(self, signum):
        self.signum = signum
        outer = getattr(self.previous, '__self__', None)
        if isinstance(outer, TerminatedAsInterrupt):
            outer._note(signum)

    def _raise(self, signum, frame):
        self._note(signum)
        raise KeyboardInterrupt

    def __enter__(self):
        self.previous = signal.signal(signal.SIGTERM, self._raise)
        return self

    def __exit__(self, *exc):
        signal.signal(signal.SIGTERM, self.previous)
        return False

    @property
    def exit_code(self):
        return 128 + int(self.signum)
