"""phev_core.processes: a thread pool that unwinds (Ctrl-C, SIGTERM, an error) drops its
queued jobs and stops the running ones at their next check instead of waiting for them;
a command's stop signal is noted, so that an error it causes is reported as the stop."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from phev_core.processes import Stopped, TerminatedAsInterrupt, check_stopping, worker_threads


def test_an_unwinding_pool_stops_its_queued_and_running_jobs():
    started = []

    def job(index):
        started.append(index)
        for _ in range(200):                      # 10 s unless stopped
            check_stopping()
            time.sleep(0.05)
        return index

    began = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with worker_threads(2) as pool:
            futures = [pool.submit(job, i) for i in range(6)]
            time.sleep(0.3)
            raise KeyboardInterrupt
    assert time.monotonic() - began < 5.0         # the six jobs would take 30 s on two threads
    assert sorted(started) == [0, 1]              # the four queued never started
    assert all(isinstance(f.exception(), Stopped) for f in futures[:2])
    assert all(f.cancelled() for f in futures[2:])
    check_stopping()                              # cleared: a later pool runs its jobs
    with worker_threads(2) as pool:
        assert list(pool.map(lambda x: 2 * x, [1, 2, 3])) == [2, 4, 6]


def test_a_pool_that_ends_normally_waits_for_its_jobs():
    with worker_threads(2) as pool:
        futures = [pool.submit(lambda: (time.sleep(0.1), check_stopping(), 'done')[2]) for _ in range(4)]
    assert [f.result() for f in futures] == ['done'] * 4


@pytest.mark.parametrize('signum, code', [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_signal_is_noted_and_the_handlers_restored(signum, code):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), sys.unraisablehook
    with TerminatedAsInterrupt() as outer:
        with pytest.raises(KeyboardInterrupt):
            with TerminatedAsInterrupt() as inner:
                assert not inner.requested
                os.kill(os.getpid(), signum)
                time.sleep(1.0)                   # the handler runs at the next bytecode
                pytest.fail('the signal raised nothing')
        assert inner.requested and outer.requested     # noted on the enclosing one too
        assert inner.signum == outer.signum == signum and outer.exit_code == code
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), sys.unraisablehook) == before


def test_an_ignored_ctrl_c_stays_ignored():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with TerminatedAsInterrupt() as stop:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
        assert not stop.requested and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_ctrl_c_inside_a_callback_is_left_to_the_command():
    """A KeyboardInterrupt that Python cannot raise (it landed in a callback, as in numba's
    compiler) prints no 'Exception ignored' traceback; other such errors still do. In a
    process of its own: pytest puts a hook of its own in the way."""
    script = textwrap.dedent('''
        from phev_core.processes import TerminatedAsInterrupt

        class Raises:
            def __init__(self, error):
                self.error = error

            def __del__(self):
                raise self.error

        with TerminatedAsInterrupt():
            Raises(KeyboardInterrupt())
            Raises(ValueError('a callback failed'))
        print('went on')
    ''')
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=60)
    assert done.stdout == 'went on\n', done.stderr
    assert 'KeyboardInterrupt' not in done.stderr and 'ValueError: a callback failed' in done.stderr


def test_ctrl_c_while_a_command_s_module_is_imported_ends_in_one_line(tmp_path):
    """phev_core.commands.lazy_main: Ctrl-C while the command's module is still being
    imported (a module that sleeps in its import stands in for numba's and rclpy's) exits
    130 with one line naming the command, no traceback; a module that imports runs its main."""
    (tmp_path / 'slow_import.py').write_text("print('importing', flush=True)\nimport time\ntime.sleep(30)\n")
    (tmp_path / 'quick_import.py').write_text("def main():\n    print('ran')\n    return 3\n")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from phev_core.commands import lazy_main; "
            "sys.exit(lazy_main(sys.argv[2], sys.argv[3])())")
    process = subprocess.Popen([sys.executable, '-c', code, str(tmp_path), 'slow', 'slow_import'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == 'importing'
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=20)
    assert process.returncode == 130 and err.strip() == 'slow: interrupted', err
    done = subprocess.run([sys.executable, '-c', code, str(tmp_path), 'quick', 'quick_import'], capture_output=True,
                          text=True, timeout=20)
    assert done.returncode == 3 and done.stdout.strip() == 'ran', done.stderr
