"""Controllers: NMPC (acados, CasADi), DOMPC, and a PID baseline."""
