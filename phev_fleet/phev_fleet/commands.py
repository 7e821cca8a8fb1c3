"""The console scripts of phev_fleet (phev_core.commands.lazy_main: each command's module is
imported when it runs, so that Ctrl-C during its imports ends in one line)."""

from phev_core.commands import lazy_main

fleet_synth = lazy_main('fleet_synth', 'phev_fleet.cli.fleet_synth')
fleet_plan = lazy_main('fleet_plan', 'phev_fleet.cli.fleet_plan')
fleet_eval = lazy_main('fleet_eval', 'phev_fleet.cli.fleet_eval')
fleet_report = lazy_main('fleet_report', 'phev_fleet.cli.fleet_report')
