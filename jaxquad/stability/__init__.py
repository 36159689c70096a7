"""Condition (3.4): a-posteriori extrema in the carry, a-priori bounds, worst-case criteria."""
