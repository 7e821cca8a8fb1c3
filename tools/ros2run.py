"""Run an executable of a built package the way `ros2 run PKG EXE` finds it.

For machines without the ros2 CLI (the PyPI-wheel set-up of this project): look up the
package prefix in the ament index (AMENT_PREFIX_PATH), then exec lib/<pkg>/<exe>.
Usage: python tools/ros2run.py PKG EXE [ARGS...]
"""

import os
import sys

from ament_index_python.packages import PackageNotFoundError, get_package_prefix


def main():
    if len(sys.argv) < 3 or sys.argv[1] in ('-h', '--help'):
        print(__doc__.strip())
        return 0 if len(sys.argv) > 1 else 2
    package, executable = sys.argv[1], sys.argv[2]
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        print(f"ros2run: package '{package}' not found in AMENT_PREFIX_PATH; "
              "build the workspace and source install/setup.bash", file=sys.stderr)
        return 1
    path = os.path.join(prefix, 'lib', package, executable)
    if not os.access(path, os.X_OK):
        print(f"ros2run: no executable '{executable}' in {os.path.dirname(path)}", file=sys.stderr)
        return 1
    os.execv(path, [path] + sys.argv[3:])


if __name__ == '__main__':
    sys.exit(main())
