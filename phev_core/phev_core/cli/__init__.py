"""Command-line tools of phev_core (installed under lib/phev_core for `ros2 run`)."""
