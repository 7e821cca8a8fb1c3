#!/usr/bin/env bash
# The launch file against the real ROS 2 Jazzy launch and launch_ros, which have no PyPI
# wheel (so the suite skips its launch test here): with checkouts of their jazzy sources,
# this builds composition_interfaces (launch_ros imports it) against the venv's wheels,
# runs the launch-file test, and drives one trip through launch.LaunchService, as
# `ros2 launch phev_bringup commute.launch.py` does, recording a bag it then reads.
#
#   git clone -b jazzy https://github.com/ros2/launch /tmp/launch
#   git clone -b jazzy https://github.com/ros2/launch_ros /tmp/launch_ros
#   git clone -b jazzy https://github.com/ros2/rcl_interfaces /tmp/rcl_interfaces
#   make build && tools/launch_check.sh /tmp/launch /tmp/launch_ros /tmp/rcl_interfaces
#
# Needs pip access for osrf-pycommon (launch's process helpers). Writes only to a
# temporary folder, which it removes.
set -eo pipefail

if [[ "$1" == "-h" || "$1" == "--help" ]]; then
    sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'
    exit 0
fi
if [[ $# -ne 3 ]]; then
    echo "usage: $0 LAUNCH_SRC LAUNCH_ROS_SRC RCL_INTERFACES_SRC (--help: what it does)" >&2
    exit 2
fi
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
LAUNCH_SRC="$(cd "$1" && pwd)"; LAUNCH_ROS_SRC="$(cd "$2" && pwd)"; RCL_INTERFACES_SRC="$(cd "$3" && pwd)"
for path in "$LAUNCH_SRC/launch/launch/__init__.py" "$LAUNCH_ROS_SRC/launch_ros/launch_ros/__init__.py" \
            "$RCL_INTERFACES_SRC/composition_interfaces/package.xml" "$ROOT/install/setup.bash"; do
    [[ -f "$path" ]] || { echo "launch_check: $path: not found (a jazzy checkout of each, and make build first)" >&2; exit 2; }
done

WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
cd "$ROOT"
source .venv/bin/activate
export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-91}"
source install/setup.bash

echo "launch_check: building composition_interfaces from $RCL_INTERFACES_SRC"
mkdir -p "$WORK/src" && cp -r "$RCL_INTERFACES_SRC/composition_interfaces" "$WORK/src/"
colcon build --base-paths "$WORK/src" --build-base "$WORK/build" --install-base "$WORK/install" \
    --event-handlers console_cohesion- summary- --cmake-args -DBUILD_TESTING=OFF -Wno-dev \
    "-DCMAKE_PROJECT_INCLUDE=$ROOT/phev_msgs/cmake/drop_missing_wheel_includes.cmake" > "$WORK/build.log" 2>&1 \
    || { tail -30 "$WORK/build.log" >&2; echo "launch_check: composition_interfaces did not build" >&2; exit 1; }
source "$WORK/install/setup.bash"
pip install --disable-pip-version-check -q --target "$WORK/python" osrf-pycommon
export PYTHONPATH="$LAUNCH_SRC/launch:$LAUNCH_ROS_SRC/launch_ros:$WORK/python:$PYTHONPATH"
python -c "import launch, launch_ros; print('launch_check: launch from', launch.__file__, '\nlaunch_check: launch_ros from', launch_ros.__file__)"

echo "launch_check: the launch-file test"
(cd tests && pytest -q -p no:cacheprovider -rs test_commute.py -k launch_file) | tee "$WORK/test.log"
grep -q '1 passed' "$WORK/test.log" || { echo "launch_check: the launch-file test did not pass" >&2; exit 1; }

echo "launch_check: one trip through launch.LaunchService (hilly_cd trip_024, recorded)"
timeout -s INT 600 python - "$WORK/bag" <<'EOF'
import sys

import launch
from ament_index_python.packages import get_package_share_directory
from launch.launch_description_sources import PythonLaunchDescriptionSource

service = launch.LaunchService()
service.include_launch_description(launch.actions.IncludeLaunchDescription(
    PythonLaunchDescriptionSource(get_package_share_directory('phev_bringup') + '/launch/commute.launch.py'),
    launch_arguments=[('scenario', 'bags/hilly_cd/scenario.yaml'), ('trip_bag', 'bags/hilly_cd/trip_024'),
                      ('record', sys.argv[1])]))
sys.exit(service.run())
EOF
python - "$WORK/bag" <<'EOF'
import sys

from phev_comparison.report.reading import read_run

run = read_run(sys.argv[1])
print(f"launch_check: the launched run's bag: {run.distance_km:.2f} km, final SoC {run.final_soc:.3f}, "
      f"fuel {run.fuel_kg:.3f} kg, {'complete' if run.complete else 'NOT complete: ' + run.problem}")
sys.exit(0 if run.complete else 1)
EOF
echo "launch_check: passed"
