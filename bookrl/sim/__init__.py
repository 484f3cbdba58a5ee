"""Physics: one PyBullet client per scene (`scene`), scenes spread over worker processes (`pool`,
each running `worker`'s loop), pools kept for a protocol's runs (`pool_cache`)."""
