"""Sensor models: what the controller sees of the plant state (:mod:`jaxquad.sensing.base`)."""
