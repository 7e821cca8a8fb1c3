"""phev_bringup's console scripts forward to phev_comparison's, so that `ros2 run phev_bringup
commute` (and report, recorder, cycle, calibrate) keeps working beside `ros2 run
phev_comparison commute`."""

from phev_comparison.commands import calibrate, commute, cycle, recorder, report  # noqa: F401 (re-exported)
