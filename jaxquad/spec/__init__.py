"""The spec language: sweep specs (:mod:`.sweep`, its sections and checks), the values every
section shares, Monte Carlo distributions, report options, the variant table (sampling) and
tuning specs (:mod:`.tune`, the ``[tune]`` options and the optax chain)."""
