# cython: boundscheck=False, wraparound=False
"""Placeholder until the block-clustering kernel lands."""
