"""The console scripts of phev_bringup (phev_core.commands.lazy_main: each command's module is
imported when it runs, so that Ctrl-C during its imports ends in one line)."""

from phev_core.commands import lazy_main

commute = lazy_main('commute', 'phev_bringup.cli.commute')
report = lazy_main('report', 'phev_bringup.cli.report_cli')
recorder = lazy_main('recorder', 'phev_bringup.recorder')
cycle = lazy_main('cycle', 'phev_bringup.cli.cycle')
calibrate = lazy_main('calibrate', 'phev_bringup.cli.calibrate')
