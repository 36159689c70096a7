"""The tuning methods as ask/tell searches (:mod:`jaxquad.tuning.search.base`), one module
each; :mod:`jaxquad.tuning.loop` runs any of them, :mod:`jaxquad.tuning.methods` names them."""
