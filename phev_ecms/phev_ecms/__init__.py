"""phev_ecms: the ECMS torque split (paper Sec. 5.1, Eq. 19) and its equivalence-factor
laws (Eqs. 20-23), the constant-lambda oracle, and the 100 Hz ECMS node."""
