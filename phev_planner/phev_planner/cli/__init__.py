"""Command-line tools of phev_planner (installed under lib/phev_planner for `ros2 run`)."""
