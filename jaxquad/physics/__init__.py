"""The vehicle: parameters, state, rigid-body dynamics, rotors and mixer."""
