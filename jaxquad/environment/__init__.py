"""Environment models: external forces and torques on the vehicle (:mod:`jaxquad.environment.base`)."""
