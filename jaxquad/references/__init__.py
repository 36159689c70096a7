"""What the vehicle is asked to follow: angle references, position paths, the outer loop."""
