"""The study store: every study's output folder (:mod:`.folder`, its manifest and identity
:mod:`.manifest`), a sweep's parts and their merge (:mod:`.parts`), atomic I/O, the lock on
OUT, provenance."""
