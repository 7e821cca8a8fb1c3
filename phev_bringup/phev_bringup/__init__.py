"""phev_bringup: parameter files, launch file, the runner that composes the nodes, the
recorder and the report.

Empty until its issue lands: no code here pretends to run an experiment yet.
"""
