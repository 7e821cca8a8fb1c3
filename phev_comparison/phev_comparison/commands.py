"""The console scripts of phev_comparison (phev_core.commands.lazy_main: each command's module
is imported when it runs, so that Ctrl-C during its imports ends in one line)."""

from phev_core.commands import lazy_main

commute = lazy_main('commute', 'phev_comparison.cli.commute')
report = lazy_main('report', 'phev_comparison.cli.report_cli')
recorder = lazy_main('recorder', 'phev_comparison.recorder')
cycle = lazy_main('cycle', 'phev_comparison.cli.cycle')
calibrate = lazy_main('calibrate', 'phev_comparison.cli.calibrate')
