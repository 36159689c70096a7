"""The analyses built on sweeps and tuning, returning data: compare, falsify, realism,
certificates. Their folders are written by :mod:`jaxquad.runs`."""
