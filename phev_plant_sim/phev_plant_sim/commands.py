"""The console scripts of phev_plant_sim (phev_core.commands.lazy_main: each command's module is
imported when it runs, so that Ctrl-C during its imports ends in one line)."""

from phev_core.commands import lazy_main

plant_node = lazy_main('plant_node', 'phev_plant_sim.plant_node')
