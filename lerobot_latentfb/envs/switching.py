"""A known switching feedback system as a LeRobot env `switching`: the closed loop of the segmentation benchmark.

`--env.system=<dataset root>` names a dataset of the switching family; the env reads the system from the JSON
sidecar that dataset carries (`meta/switching_system.json`: the switching rule's scores, the goals, the start
region, the observation map), not from the code that wrote it, so a task module never imports another. The plant is
the demos' one, x_{t+1} = x_t + u_t with x kept on the float32 grid the dataset stores; the action is the
displacement u in x space. The observation (`agent_pos` → `observation.state`) is what the dataset's frames hold: x
itself (`observed="state"`) or the fixed nonlinear map y = W2 tanh(W1 x + b1) (`observed="nonlinear"`).

A start is drawn from the reset seed in the dataset's start region (progress θ_1 − U(progress_depth) along the
direction v, plus a random offset orthogonal to v of rms offset_rms), so evaluation episodes start where demos do
without replaying them. An episode lasts the demos' length. `info` at every reset and step carries the truth of the
state the observation shows: `true_state` (x) and `true_skill` (the switching rule on x); `info["is_success"]` is
True only at the final step, iff x ends in the last skill's slab, where every demo settles (a distance to the last
goal would depend on the action noise, `distance_to_last_goal` in `info`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_latentfb.envs.vector import seeded, single_task_vector_env
from lerobot_latentfb.errors import LatentFBError

STATE_KEY = "agent_pos"  # raw key → observation.state
SIDECAR = Path("meta", "switching_system.json")  # the switching family's system file, in a dataset root
FIX = "pass --env.system=<a dataset root written by datasets.switching_family.write_system>"


def read_sidecar(root: str | Path | None) -> dict[str, Any]:
    """The system file of the dataset at `root`, as JSON gives it."""
    path = Path(root or "") / SIDECAR
    if root is None or not path.is_file():
        raise LatentFBError("env.system", f"a switching-family dataset root with {SIDECAR}",
                            f"no file {path}" if root is not None else "None", FIX)  # fmt: skip
    return json.loads(path.read_text())


class SwitchingEnv(gym.Env):
    """The plant x_{t+1} = x_t + u_t of one switching system. Observation: {'agent_pos': x (D,) or y (H,)}."""

    metadata = {"render_modes": []}

    def __init__(self, system: str):
        sidecar = read_sidecar(system)
        self.weights, self.biases = np.array(sidecar["score_weights"]), np.array(sidecar["score_biases"])
        self.goals, self.direction = np.array(sidecar["goals"]), np.array(sidecar["direction"])
        self.first_threshold = float(sidecar["thresholds"][0])
        self.depth, self.offset_rms = sidecar["start"]["progress_depth"], sidecar["start"]["offset_rms"]
        self.map = None if sidecar["map_w1"] is None else [np.array(sidecar[k]) for k in ("map_w1", "map_b1", "map_w2")]
        self._max_episode_steps = sidecar["spec"]["steps"]  # read by lerobot's rollout()
        self.task = self.task_description = dataset_task(system)
        self.state_dim = len(self.direction)
        obs_dim = self.state_dim if self.map is None else len(self.map[1])
        self.observation_space = gym.spaces.Dict(
            {STATE_KEY: gym.spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)}
        )
        self.action_space = gym.spaces.Box(-np.inf, np.inf, shape=(self.state_dim,), dtype=np.float32)
        self.x, self.steps = np.zeros(self.state_dim), 0

    def true_skill(self, x: np.ndarray) -> int:
        """The switching rule: argmax_c (w_c · x + b_c)."""
        return int(np.argmax(self.weights @ x + self.biases))

    def observe(self, x: np.ndarray) -> np.ndarray:
        if self.map is None:
            return x.astype(np.float32)
        w1, b1, w2 = self.map
        return (w2 @ np.tanh(w1 @ x + b1)).astype(np.float32)

    def _info(self, final: bool) -> dict[str, Any]:
        skill = self.true_skill(self.x)
        return {"is_success": final and skill == len(self.goals) - 1, "true_state": self.x.copy(), "true_skill": skill,
                "distance_to_last_goal": float(np.linalg.norm(self.x - self.goals[-1]))}  # fmt: skip

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A start in the dataset's start region, drawn from the (seeded) np_random."""
        super().reset(seed=seed)
        offset = self.np_random.standard_normal(self.state_dim) * self.offset_rms / np.sqrt(self.state_dim - 1)
        offset -= (offset @ self.direction) * self.direction  # orthogonal to v
        progress = self.first_threshold - self.np_random.uniform(*self.depth)
        self.x = (progress * self.direction + offset).astype(np.float32).astype(np.float64)
        self.steps = 0
        return {STATE_KEY: self.observe(self.x)}, self._info(final=False)

    def step(self, action: np.ndarray):
        u = np.asarray(action, dtype=np.float64)
        if u.shape != (self.state_dim,) or not np.isfinite(u).all():
            raise LatentFBError("action", f"a finite displacement of shape ({self.state_dim},)",
                                f"shape {u.shape}, finite: {bool(np.isfinite(u).all())}",
                                "evaluate a policy trained on this system's dataset")  # fmt: skip
        self.x = (self.x + u).astype(np.float32).astype(np.float64)  # the dataset's float32 grid, as its demos
        self.steps += 1
        truncated = self.steps >= self._max_episode_steps
        return {STATE_KEY: self.observe(self.x)}, 0.0, False, truncated, self._info(final=truncated)


def dataset_task(root: str | Path) -> str:
    """The task string of the dataset's frames (one per system), which lerobot's rollout gives the policy."""
    return str(pd.read_parquet(Path(root) / "meta" / "tasks.parquet").index[0])


def make_switching_env(seed: int | None = None, **kwargs: Any) -> SwitchingEnv:
    """One SwitchingEnv (a module-level factory: pickles into AsyncVectorEnv workers)."""
    return seeded(SwitchingEnv(**kwargs), seed)


@EnvConfig.register_subclass("switching")
@dataclass
class SwitchingEnvConfig(EnvConfig):
    """`--env.type=switching --env.system=<dataset root>`: run the switching system that dataset was drawn from."""

    system: str | None = None  # a switching-family dataset root (its meta/switching_system.json is the system)
    task: str | None = None  # set to the dataset's task string
    fps: int | None = None  # set to the dataset's fps
    features: dict[str, PolicyFeature] = field(default_factory=dict)  # set from the system's dimensions
    features_map: dict[str, str] = field(default_factory=lambda: {ACTION: ACTION, STATE_KEY: OBS_STATE})

    def __post_init__(self):
        sidecar = read_sidecar(self.system)
        self.system = str(self.system)
        self.task = dataset_task(self.system)
        self.fps = json.loads((Path(self.system) / "meta" / "info.json").read_text())["fps"]
        d = len(sidecar["direction"])
        obs_dim = d if sidecar["map_w1"] is None else len(sidecar["map_b1"])
        self.features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(d,)),
                         STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(obs_dim,))}  # fmt: skip

    @property
    def episode_length(self) -> int:
        return read_sidecar(self.system)["spec"]["steps"]

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {"system": self.system}

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{'switching': {0: VectorEnv}}, the single-task shape lerobot-eval iterates over."""
        return single_task_vector_env(self.type, make_switching_env, self.gym_kwargs, n_envs, use_async_envs)
