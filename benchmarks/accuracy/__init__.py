"""How accurate is a run for its cost: solvers, steps, precision, stability limits."""
