"""The console scripts of phev_core, and ``lazy_main``, which every package's commands module
uses: a command's module is imported only when the command runs, inside a guard, so that
Ctrl-C during its imports (numpy, numba, cvxpy, rclpy: up to a second) ends in one line
and exit 130, as Ctrl-C does later, instead of a traceback."""

import importlib
import sys


def lazy_main(command, module):
    """The entry point of ``command``: ``module``'s main(), imported when called."""
    def main():
        try:
            target = importlib.import_module(module).main
        except KeyboardInterrupt:
            print(f"{command}: interrupted", file=sys.stderr)
            return 130
        return target()
    main.__doc__ = f"{command}: {module}.main, imported when run"
    return main


import_trip = lazy_main('import_trip', 'phev_core.cli.import_trip')
trip_summary = lazy_main('trip_summary', 'phev_core.cli.trip_summary')
model_fit = lazy_main('model_fit', 'phev_core.cli.model_fit')
synth_trips = lazy_main('synth_trips', 'phev_core.cli.synth_trips')
