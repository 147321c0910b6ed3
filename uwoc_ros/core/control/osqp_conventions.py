"""OSQP's conventions that both MPCs build on, written once without importing osqp.

``test/test_mpc.py`` holds them against the installed osqp (``osqp.constant``), so that the
QP builders can stay free of the solver and the solver wrappers agree with them.
"""

OSQP_INFINITY = 1.0e30          # OSQP treats bounds beyond this as infinite (OSQP_INFTY)
OSQP_SOLVED = 1                 # OSQP status_val of 'solved' (OSQP_SOLVED)
