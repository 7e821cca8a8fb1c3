"""Command-line tools of phev_bringup (installed under lib/phev_bringup for `ros2 run`)."""
