"""Shared fixtures: project paths and short real trip segments; the suite's cache and the
lock that keeps a ``serial`` test alone when pytest-xdist runs the suite in parallel."""

import atexit
import fcntl
import os
import shutil
import signal
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / 'data' / 'motives'
BAGS = ROOT / 'bags'

# Tests talk over DDS only on this machine.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# Ctrl-C as a terminal delivers it: a suite started in the background (`&`, nohup) inherits an
# ignored SIGINT, which its tests and every command they start would keep (the commands leave
# an ignored Ctrl-C ignored), and the tests of Ctrl-C would then see none.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
# The commutes the tests run share one cache of plans and yardsticks (phev_core.cache), of
# this session only: never the user's, and what one test computes another reuses. The
# pytest-xdist workers take their controller's (they inherit its environment).
if os.environ.get('PYTEST_XDIST_WORKER') and os.environ.get('PHEV_CACHE_DIR', '').startswith(
        os.path.join(tempfile.gettempdir(), 'phev-test-cache-')):
    _CACHE = os.environ['PHEV_CACHE_DIR']
else:
    _CACHE = tempfile.mkdtemp(prefix='phev-test-cache-')
    os.environ['PHEV_CACHE_DIR'] = _CACHE
    atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)

# Each pytest-xdist worker talks over a ROS domain of its own (the in-process node tests use
# the default domain): the nodes of two workers' tests must not hear each other.
if os.environ.get('PYTEST_XDIST_WORKER'):
    from phev_comparison.ros_engine import claim_domain

    os.environ['ROS_DOMAIN_ID'] = str(claim_domain())


@contextmanager
def _alone_or_shared(serial):
    """Held over one test (setup, call and teardown): shared by the tests of every worker; a
    ``serial`` test takes it alone, so its wall-clock deadlines see no other test's load.
    Two locks, so that a waiting serial test is not starved: new tests wait on the first
    while it is held, the test the other worker is running finishes on the second."""
    with open(os.path.join(_CACHE, '.serial-intent'), 'a') as intent, \
            open(os.path.join(_CACHE, '.serial'), 'a') as test:
        if serial:
            fcntl.flock(intent, fcntl.LOCK_EX)
            fcntl.flock(test, fcntl.LOCK_EX)
        else:
            fcntl.flock(intent, fcntl.LOCK_SH)
            fcntl.flock(test, fcntl.LOCK_SH)
            fcntl.flock(intent, fcntl.LOCK_UN)
        yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if not os.environ.get('PYTEST_XDIST_WORKER'):
        yield
        return
    with _alone_or_shared(item.get_closest_marker('serial') is not None):
        yield


def write_csv(path, rows, header='t_s,speed_kmh,latitude_deg,longitude_deg,altitude_m',
              comment='# test trip; logged start 2023-05-10 14:14:22.340281; 1 Hz'):
    lines = ([comment] if comment else []) + ([header] if header is not None else [])
    lines += [','.join(str(cell) for cell in row) for row in rows]
    path.write_text('\n'.join(lines) + '\n')
    return path


def real_rows(count=120, start=200):
    """``count`` rows of the real trip 021 from row ``start`` (a short segment)."""
    lines = (DATA / 'trip_021.csv').read_text().splitlines()[2:]
    return [line.split(',') for line in lines[start:start + count]]


@pytest.fixture
def segment_csv(tmp_path):
    """A 2-minute segment of real trip 021, times starting at 0."""
    rows = real_rows()
    t0 = float(rows[0][0])
    rows = [[f"{float(row[0]) - t0:g}"] + row[1:] for row in rows]
    return write_csv(tmp_path / 'segment.csv', rows)


def ros_domain():
    """A ROS domain no other run on this machine is using (phev_comparison.ros_engine.claim_domain,
    the lock held until the test session ends): runs of the suite side by side, or a
    commute beside it, never hear each other's nodes."""
    from phev_comparison.ros_engine import claim_domain

    return claim_domain()
