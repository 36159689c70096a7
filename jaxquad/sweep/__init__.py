"""The sweep engine, returning data: the chunk plan and one chunk's rows (:mod:`.chunks`), the
batch sharding and the hosts' barrier (:mod:`.devices`), the progress line, the memory checks.
:func:`jaxquad.runs.sweep.run_sweep` drives it through a study folder."""
