"""Command-line tools of phev_comparison (in lib/phev_comparison for `ros2 run`; phev_bringup forwards them)."""
