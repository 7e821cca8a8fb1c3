"""Shared fixtures: project paths and short real trip segments."""

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / 'data' / 'motives'
BAGS = ROOT / 'bags'

# Tests talk over DDS only on this machine.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# The commutes the tests run share one cache of plans and yardsticks (phev_core.cache), of
# this session only: never the user's, and what one test computes another reuses.
_CACHE = tempfile.mkdtemp(prefix='phev-test-cache-')
os.environ['PHEV_CACHE_DIR'] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)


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
    """A ROS domain no other run on this machine is using (phev_bringup.ros_engine.claim_domain,
    the lock held until the test session ends): runs of the suite side by side, or a
    commute beside it, never hear each other's nodes."""
    from phev_bringup.ros_engine import claim_domain

    return claim_domain()
