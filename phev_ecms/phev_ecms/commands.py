"""The console scripts of phev_ecms (phev_core.commands.lazy_main: each command's module is
imported when it runs, so that Ctrl-C during its imports ends in one line)."""

from phev_core.commands import lazy_main

ecms_node = lazy_main('ecms_node', 'phev_ecms.ecms_node')
