"""phev_bringup: the launch file, the Foxglove layout of a run bag, and the commands of
phev_comparison under this package's name (``ros2 run phev_bringup commute``)."""
