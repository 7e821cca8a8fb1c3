"""phev_bringup: parameter files, launch file, the comparison (strategies, the ROS and
library engines, yardsticks, planning), the recorder and the report."""
