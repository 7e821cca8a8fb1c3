"""The console scripts of phev_planner (phev_core.commands.lazy_main: each command's module is
imported when it runs, so that Ctrl-C during its imports ends in one line)."""

from phev_core.commands import lazy_main

route_fit = lazy_main('route_fit', 'phev_planner.cli.route_fit')
plan = lazy_main('plan', 'phev_planner.cli.plan')
planner_node = lazy_main('planner_node', 'phev_planner.planner_node')
