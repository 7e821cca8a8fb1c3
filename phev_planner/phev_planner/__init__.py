"""phev_planner: route fitting (paper Sec. 4, Eq. 18), convex SoC reference (Sec. 3.1,
Table 2) and DP cost-to-go (Sec. 3.2, Eq. 17), and the planner node that serves plans.

Empty until its issue lands: no code here pretends to plan yet.
"""
