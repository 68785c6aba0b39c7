"""Benchmark support: the peers of our MPC (cvxpy, do-mpc) written the way their users would.

Nothing here is needed to run the product; the peers are the optional ``bench`` extra.
"""
