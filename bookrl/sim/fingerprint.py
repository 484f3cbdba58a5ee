"""A digest of everything PyBullet reports about one client's world: equal digests, equal visible state.

Every body's base pose and velocity, every joint's state, every link's state and every contact point. PyBullet's
contact caches (warm-start impulses) are not visible through its API, so an unchanged digest is necessary for a
fixed point of the simulation but not proof of one. experiments/stalls/stall_fixed_point.py fingerprints stalled
episodes with it.
"""

from __future__ import annotations

import hashlib


def scene_fingerprint(c) -> bytes:
    """Digest of everything PyBullet reports about one client's world (c: its client handle)."""
    h = hashlib.sha1()
    for b in range(c.getNumBodies()):
        body = c.getBodyUniqueId(b)
        h.update(repr((c.getBasePositionAndOrientation(body), c.getBaseVelocity(body))).encode())
        joints = list(range(c.getNumJoints(body)))
        if joints:
            h.update(repr(c.getJointStates(body, joints)).encode())
            h.update(repr(c.getLinkStates(body, joints, computeLinkVelocity=1)).encode())
    h.update(repr(c.getContactPoints()).encode())
    return h.digest()
