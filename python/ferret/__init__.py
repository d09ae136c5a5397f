"""ferret from Python: batch runs, a batched ObjectNav environment with Habitat's observation
names, and Python policies beside ferret's Rust strategies in one world.

The Rust crates are the only implementation; this package is a thin layer over them
(``ferret._native``).
"""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from typing import Callable, Dict, Iterable, List, Optional

import numpy as np

from . import _native
from ._native import FerretError

__all__ = [
    "ACTIONS",
    "BatchEnv",
    "EpisodeResults",
    "FerretError",
    "PolicyError",
    "read_episodes",
    "render_view",
    "run",
]

#: Habitat's ObjectNav action ids, in order.
ACTIONS = ("STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", "LOOK_UP", "LOOK_DOWN")


class PolicyError(RuntimeWarning):
    """A Python policy raised (or returned bad actions): its episodes ended as ``failed_run``
    with the message in their ``error`` field; every other episode went on."""


class EpisodeResults(list):
    """Per-episode results, one dict per ``episodes.jsonl`` line."""

    def to_pandas(self):
        """The results as a ``pandas.DataFrame`` (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(list(self))


def read_episodes(path: str) -> EpisodeResults:
    """The results of a run folder (or of an ``episodes.jsonl`` file)."""
    if os.path.isdir(path):
        path = os.path.join(path, "episodes.jsonl")
    with open(path, encoding="utf-8") as f:
        return EpisodeResults(json.loads(line) for line in f if line.strip())


def run(
    suite: str,
    out: Optional[str] = None,
    strategies: Optional[Iterable[str]] = None,
    parallel: Optional[int] = None,
    threads: Optional[int] = None,
    vlm: str = "simulated",
    policies: Optional[Dict[str, Callable]] = None,
    seed: Optional[int] = None,
    report: bool = True,
) -> EpisodeResults:
    """Runs a suite exactly as ``ferret run`` does (the same files in ``out``) and returns
    every episode's result.

    ``policies`` maps strategy labels to callables: each gets the batched observations of all
    live agents of its label (Habitat's keys plus ``episode_id``) and returns one action id per
    agent. A label the suite does not list joins it as an ``external`` strategy.
    """
    argv = [suite]
    if out is not None:
        argv += ["--out", str(out)]
    if strategies is not None:
        argv += ["--strategies", ",".join(strategies)]
    if parallel is not None:
        argv += ["--parallel", str(parallel)]
    if threads is not None:
        argv += ["--threads", str(threads)]
    if seed is not None:
        argv += ["--seed", str(seed)]
    argv += ["--vlm", vlm]
    if not report:
        argv.append("--no-report")
    folder = _native.run(argv, policies)
    results = read_episodes(folder)
    failed = [
        r for r in results if r.get("status") == "failed_run" and r.get("strategy") in (policies or {})
    ]
    if failed:
        warnings.warn(
            f"{len(failed)} episodes of Python policies failed; first: episode "
            f"{failed[0]['episode_id']}: {failed[0].get('error', '')}",
            PolicyError,
            stacklevel=2,
        )
    return results


def render_view(suite: str, scene_id: str, position, yaw: float, pitch: float = 0.0, camera: str = "fast"):
    """``(rgb, depth, semantic)`` the simulator renders at a pose of one of a suite's scenes."""
    return _native.render_view(suite, scene_id, [float(x) for x in position], float(yaw), float(pitch), camera)


class BatchEnv:
    """``num_envs`` ObjectNav episodes of a suite stepped together in one ferret world.

    ``reset()`` returns the first observations; ``step(actions)`` takes one Habitat action id
    per slot and returns ``(obs, done, info)``. Observations use Habitat's keys and dtypes:
    ``rgb`` uint8 [N,H,W,3], ``depth`` float32 [N,H,W,1] (metres, or [0, 1] with
    ``normalize_depth``), ``semantic`` uint32 [N,H,W], ``gps`` float32 [N,2], ``compass``
    float32 [N,1], ``objectgoal`` int64 [N,1]. A finished slot is refilled with the suite's next
    episode (its ``info`` holds ``distance_to_goal``, ``success``, ``spl``, ``softspl``) until
    the suite is exhausted; ``active`` tells which slots hold an episode.
    """

    def __init__(
        self,
        suite: str,
        num_envs: int,
        camera: str = "fast",
        sensors: Iterable[str] = ("rgb", "depth", "semantic"),
        out: Optional[str] = None,
        normalize_depth: bool = False,
        threads: Optional[int] = None,
    ):
        _native.init_threads(threads)
        if out is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="ferret-env-")
            out = self._tmp.name
        self.out = str(out)
        self.num_envs = int(num_envs)
        self.sensors = tuple(sensors)
        self._env = _native.BatchEnv(suite, self.num_envs, camera, list(self.sensors), self.out, normalize_depth)
        self.width, self.height, self.min_depth, self.max_depth = self._env.camera
        self.normalize_depth = normalize_depth

    def reset(self) -> Dict[str, np.ndarray]:
        return self._env.reset()

    def step(self, actions):
        a = np.asarray(actions)
        if a.ndim != 1 or a.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected shape ({self.num_envs},), got {a.shape}")
        if a.size and not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions: expected integer Habitat action ids, got dtype {a.dtype}")
        return self._env.step(np.ascontiguousarray(a, dtype=np.int64))

    @property
    def active(self) -> np.ndarray:
        return self._env.active

    @property
    def finished(self) -> bool:
        return self._env.finished

    @property
    def poses(self) -> np.ndarray:
        """[N, 5]: base x, y, z (m), yaw, pitch (rad) — for checks; agents get GPS+compass."""
        return self._env.poses

    @property
    def episode_ids(self) -> List[str]:
        return self._env.episode_ids

    @property
    def episodes_done(self) -> EpisodeResults:
        """Finished episodes so far, as ``episodes.jsonl`` lines."""
        return EpisodeResults(json.loads(s) for s in self._env.episodes_done_json)

    def close(self) -> None:
        self._env.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
