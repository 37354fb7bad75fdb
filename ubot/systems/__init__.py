"""Drake ``LeafSystem``s: balancing (LQR, centre-of-mass compensation), estimation, ..."""
