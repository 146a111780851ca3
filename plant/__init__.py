"""The simulated pneumatic test bench of the paper (eqs 1-10, Table I)."""
