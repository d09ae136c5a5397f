"""A ``gymnasium`` vector environment over :class:`ferret.BatchEnv` (needs gymnasium)."""

from __future__ import annotations

import numpy as np
import gymnasium
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from . import BatchEnv


class VectorEnv(gymnasium.vector.VectorEnv):
    """ferret's batched world as a gymnasium ``VectorEnv``: Habitat's observation dict and
    ``Discrete(6)`` actions per sub-environment, auto-reset as ferret refills slots.

    ``terminated`` is the slot's episode ending; ``truncated`` is always false (ferret ends an
    episode at its step limit as Habitat does, as an ending). Once the suite is exhausted every
    slot is inactive and ``infos["active"]`` says so.
    """

    def __init__(self, suite: str, num_envs: int, **kwargs):
        self.env = BatchEnv(suite, num_envs, **kwargs)
        self.num_envs = num_envs
        h, w = self.env.height, self.env.width
        depth_hi = 1.0 if self.env.normalize_depth else self.env.max_depth
        single = {
            "gps": spaces.Box(-np.inf, np.inf, (2,), np.float32),
            "compass": spaces.Box(-np.pi, np.pi, (1,), np.float32),
            "objectgoal": spaces.Box(0, 5, (1,), np.int64),
        }
        if "rgb" in self.env.sensors:
            single["rgb"] = spaces.Box(0, 255, (h, w, 3), np.uint8)
        if "depth" in self.env.sensors:
            single["depth"] = spaces.Box(0.0, depth_hi, (h, w, 1), np.float32)
        if "semantic" in self.env.sensors:
            single["semantic"] = spaces.Box(0, np.iinfo(np.uint32).max, (h, w), np.uint32)
        self.single_observation_space = spaces.Dict(single)
        self.single_action_space = spaces.Discrete(6)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed=None, options=None):
        obs = self.env.reset()
        return obs, {"active": self.env.active}

    def step(self, actions):
        obs, done, infos = self.env.step(actions)
        info = {"active": self.env.active, "episode": infos}
        return obs, np.zeros(self.num_envs, dtype=np.float32), done, np.zeros(self.num_envs, dtype=bool), info

    def close(self, **kwargs):
        self.env.close()
