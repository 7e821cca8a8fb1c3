"""Every executable resolves the way `ros2 run` resolves it, and answers --help.

ros2 run looks up the package prefix in the ament index (AMENT_PREFIX_PATH) and runs
the executable file lib/<pkg>/<exe> under it; that is what the setup.cfg
[install]/[develop] script dirs must produce.
"""

import os
import subprocess
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_packages_with_prefixes

from conftest import ROOT

PACKAGES = ['phev_msgs', 'phev_core', 'phev_planner', 'phev_ecms', 'phev_plant_sim', 'phev_comparison', 'phev_bringup']
EXECUTABLES = [('phev_core', 'import_trip'), ('phev_core', 'trip_summary'), ('phev_core', 'model_fit'),
               ('phev_core', 'synth_trips'),
               ('phev_plant_sim', 'plant_node'), ('phev_planner', 'route_fit'), ('phev_planner', 'plan'),
               ('phev_planner', 'planner_node'), ('phev_ecms', 'ecms_node'),
               ('phev_comparison', 'commute'), ('phev_comparison', 'report'), ('phev_comparison', 'recorder'),
               ('phev_comparison', 'cycle'), ('phev_comparison', 'calibrate'),
               # phev_bringup forwards the comparison's commands under its own name (ros2 run phev_bringup commute)
               ('phev_bringup', 'commute'), ('phev_bringup', 'report'), ('phev_bringup', 'recorder'),
               ('phev_bringup', 'cycle'), ('phev_bringup', 'calibrate')]


def test_every_package_is_in_the_ament_index():
    indexed = get_packages_with_prefixes()
    for package in PACKAGES:
        assert package in indexed, f'{package} missing from the ament index'
        assert (Path(indexed[package]) / 'share' / package / 'package.xml').is_file()


def test_python_packages_were_built_as_ament_python():
    # colcon quietly builds a package as plain Python when catkin_pkg rejects its
    # package.xml; then there is no lib/<pkg> script dir and no ament index marker.
    for package in PACKAGES[1:]:
        prefix = Path(get_package_prefix(package))
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        assert marker.is_file(), f'{package} not registered by its own setup.py data_files'
        assert 'ament_python' in (ROOT / package / 'package.xml').read_text()


def test_every_console_script_is_declared_in_the_test_list():
    declared = set()
    for package in PACKAGES[1:]:
        lib = Path(get_package_prefix(package)) / 'lib' / package
        if lib.is_dir():
            declared |= {(package, exe.name) for exe in lib.iterdir() if os.access(exe, os.X_OK)}
    assert declared == set(EXECUTABLES)


@pytest.mark.parametrize('package, executable', EXECUTABLES)
def test_executable_runs_with_help(package, executable):
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    assert os.access(path, os.X_OK), f'{path} is not an executable file'
    result = subprocess.run([str(path), '--help'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert f'usage: {executable}' in result.stdout


def test_import_trip_reports_bad_input_without_traceback(tmp_path):
    bad = tmp_path / 'bad.csv'
    bad.write_text('t_s,speed_kmh,latitude_deg,longitude_deg,altitude_m\n0,1,43,125,200\n1,x,43,125,200\n')
    path = Path(get_package_prefix('phev_core')) / 'lib' / 'phev_core' / 'import_trip'
    result = subprocess.run([str(path), str(bad), '-o', str(tmp_path / 'out'), '--start-time', 'none'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert f"{bad}: speed_kmh = 'x': not a number on line 3" in result.stderr
    assert not (tmp_path / 'out').exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bad.csv']


FLEET = Path(get_package_prefix('phev_fleet')) / 'lib' / 'phev_fleet'


@pytest.mark.parametrize('package, executable, flag, value, text', [
    ('phev_bringup', 'cycle', '--kp', 'nan', 'expected a finite number'),
    ('phev_bringup', 'cycle', '--final-soc', '1.5', 'expected below 1'),
    ('phev_bringup', 'cycle', '--lambda0', 'inf', 'expected a finite number'),
    ('phev_bringup', 'calibrate', '--jobs', '0', 'at least 1'),
    ('phev_core', 'import_trip', '--max-gap', '0', 'expected above 0'),
    ('phev_core', 'synth_trips', '--trips', '0', 'at least 1'),
    ('phev_core', 'synth_trips', '--initial-soc', 'nan', 'expected a finite number'),
    ('phev_planner', 'plan', '--soc-points', '1', 'at least 2'),
    ('phev_planner', 'plan', '--segment-m', 'inf', 'expected a finite number'),
    ('phev_planner', 'route_fit', '--grid-m', '-1', 'expected above 0'),
    ('phev_fleet', 'fleet_eval', '--trips', '0', 'at least 1'),
    ('phev_fleet', 'fleet_eval', '--trips', '-4', 'at least 1'),
    ('phev_fleet', 'fleet_eval', '--cpus', '-1', 'at least 1'),
    ('phev_fleet', 'fleet_synth', '--cpus', '0', 'at least 1'),
    ('phev_fleet', 'fleet_synth', '--commuters', '2.5', "'2.5' is not a whole number"),
])
def test_a_numeric_option_out_of_range_is_refused_in_one_line(package, executable, flag, value, text):
    """NaN, infinite, negative or zero where it means nothing: the parser's one line names the
    option and the value (exit 2), before anything runs."""
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    result = subprocess.run([str(path), flag, value], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert f"argument {flag}" in result.stderr and text in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr
