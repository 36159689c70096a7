"""Studies from specs: spec parsing, sampling, the sweep runner and its output folder, tuning."""
