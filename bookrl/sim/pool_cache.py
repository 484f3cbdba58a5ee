"""Scene pools kept for the length of a block: a protocol's runs share the scenes of one setting.

with ScenePools() as pools:
    pool = pools.get(robot, env_cfg, N, W)   # built once (bookrl.sim.pool.ScenePool), handed out again
"""

from __future__ import annotations

import json

from bookrl.robot import RobotSpec
from bookrl.sim.pool import ScenePool


class ScenePools:
    """Scene pools kept for the length of a `with` block, one per (robot, env config, scenes, workers).

    A protocol runs several controllers on the same banks with the same env; a fresh pool for each run
    rebuilt every PyBullet client (connect alone ~20-50 ms, a scene ~50-80 ms: ~5 s for 64 scenes,
    measured), which was ~40 builds of the reproduce command. A pool handed out again is as good as a
    new one: every reset restores each scene's pristine snapshot, so a row's outcome does not depend on
    what its scene ran before (tested: a shared pool gives the same results as fresh ones). A pool
    from here ignores close() (a task's, an env's) until the block ends.
    """

    def __init__(self):
        self._pools: dict[tuple, ScenePool] = {}
        self.built = 0  # pools built (the rest of the get() calls were served from the cache)

    @staticmethod
    def _key(robot: RobotSpec, env_cfg: dict, num_envs: int, num_workers: int) -> tuple:
        return (repr(robot), json.dumps(env_cfg, sort_keys=True, default=str), int(num_envs), int(num_workers))

    def get(self, robot: RobotSpec, env_cfg: dict, num_envs: int, num_workers: int) -> ScenePool:
        """The pool of this setting, built on first use; every scene active, as in a new pool."""
        key = self._key(robot, env_cfg, num_envs, num_workers)
        pool = self._pools.get(key)
        if pool is None:
            pool = self._pools[key] = ScenePool(robot, env_cfg, num_envs, num_workers)
            pool.kept_open = True
            self.built += 1
        pool.set_active(True)
        return pool

    def close(self) -> None:
        pools, self._pools = list(self._pools.values()), {}
        for pool in pools:
            pool.kept_open = False
            pool.close()

    def __enter__(self) -> ScenePools:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
