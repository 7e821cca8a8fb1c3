"""phev_planner: route fitting (paper Sec. 4, Eq. 18), convex SoC reference (Sec. 3.1,
Table 2) and DP cost-to-go (Sec. 3.2, Eq. 17), the hindsight bound, and the planner node
that serves plans."""
