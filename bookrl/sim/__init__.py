"""Physics: one PyBullet client per scene (`scene`), scenes spread over worker processes (`pool`)."""
