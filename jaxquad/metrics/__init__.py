"""Tracking indices accumulated in the carry (ISE ... chattering): below the simulator and the
references, which both accumulate them."""
