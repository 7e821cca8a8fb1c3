"""phev_comparison: the strategy comparison (paper Sec. 6): the strategy table, the ROS and
library engines, the yardsticks, planning and calibration, the recorder and the report,
with the commands commute, cycle, calibrate, report and recorder."""
