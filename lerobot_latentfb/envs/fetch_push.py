"""FetchPush (gymnasium-robotics v4) as the paper uses it, and its LeRobot env config `fetch_push`.

The paper's variant: observation = the 25-d `observation` with the 3-d `desired_goal` appended (28-d),
3-d actions (gripper held closed), 50 steps, and success = block on target at the END of the episode.
"""

from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_latentfb.envs.vector import seeded, single_task_vector_env
from lerobot_latentfb.errors import LatentFBError

KNOWN_TASKS = ("FetchPush-v4", "FetchPushDense-v4")  # sparse / dense reward; same dynamics and success
TASK_DESCRIPTION = "Push the block to the target."
STATE_KEY = "agent_pos"  # raw key that LeRobot's preprocess_observation maps to observation.state
STATE_NAMES = [
    *(f"grip_pos_{a}" for a in "xyz"),
    *(f"block_pos_{a}" for a in "xyz"),
    *(f"block_rel_pos_{a}" for a in "xyz"),
    "finger_r",
    "finger_l",
    *(f"block_rot_{a}" for a in "xyz"),
    *(f"block_rel_velp_{a}" for a in "xyz"),
    *(f"block_velr_{a}" for a in "xyz"),
    *(f"grip_velp_{a}" for a in "xyz"),
    "finger_vel_r",
    "finger_vel_l",
    *(f"goal_{a}" for a in "xyz"),
]
# `state_split`: the robot's own dims as observation.state and the block's and goal's as observation.environment_state,
# as LeRobot's pusht gives agent_pos against the keypoints (ACT and Diffusion need an image or an environment state).
ROBOT_NAMES = [n for n in STATE_NAMES if n.startswith(("grip_", "finger_"))]
ENVIRONMENT_NAMES = [n for n in STATE_NAMES if n not in ROBOT_NAMES]
ROBOT_DIMS = np.array([STATE_NAMES.index(n) for n in ROBOT_NAMES])
ENVIRONMENT_DIMS = np.array([STATE_NAMES.index(n) for n in ENVIRONMENT_NAMES])
ENV_STATE_KEY = "environment_state"  # raw key that preprocess_observation maps to observation.environment_state
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
GRIPPER_CLOSED = -1.0


def join_split_state(split: np.ndarray) -> np.ndarray:
    """The paper's 28-d state from a split one (..., 28): the robot dims then the environment dims, in that order
    (what `state_split` stores as observation.state ⊕ observation.environment_state)."""
    full = np.empty_like(split)
    full[..., ROBOT_DIMS], full[..., ENVIRONMENT_DIMS] = split[..., : len(ROBOT_DIMS)], split[..., len(ROBOT_DIMS) :]
    return full


BLOCK_DIMS = [STATE_NAMES.index(f"block_pos_{a}") for a in "xyz"]
GOAL_DIMS = [STATE_NAMES.index(f"goal_{a}") for a in "xyz"]
GOAL_DISTANCE = 0.05  # m: gymnasium-robotics FetchPush's distance_threshold, within which the block is on target


def push_failure(states: np.ndarray) -> dict[str, Any]:
    """How a failed episode failed, from its (T, 28) observation.state rows (the paper's order): whether the block
    came within GOAL_DISTANCE of the goal at some step and left it again ("left_goal"; otherwise it never got
    there), and its last recorded distance to the goal (m; the row before the last action)."""
    distance = np.linalg.norm(states[:, BLOCK_DIMS] - states[:, GOAL_DIMS], axis=1)
    return {"left_goal": bool((distance < GOAL_DISTANCE).any()), "final_distance": float(distance[-1])}


def check_task(task: str | None) -> str:
    """Return `task` if it is a FetchPush id this module supports, else raise LatentFBError."""
    if task not in KNOWN_TASKS:
        raise LatentFBError("env.task", f"one of {list(KNOWN_TASKS)}", repr(task), f"pass --env.task={KNOWN_TASKS[0]}")
    return task


class FetchPushEnv(gym.Wrapper):
    """Flat 28-d float32 state under `agent_pos`, 3-d (or 4-d) actions, success only at the episode end.

    `info["is_success"]` is the real success at the final step (truncation) and False before it, because
    lerobot-eval counts an episode as a success when is_success is true at ANY step.
    `info["block_on_target"]` is the per-step success of the underlying env, for diagnostics.
    """

    task_description = TASK_DESCRIPTION

    def __init__(self, env: gym.Env, task: str, use_gripper: bool = False, state_split: bool = False):
        super().__init__(env)
        self.task = task
        self.use_gripper = use_gripper
        self.state_split = state_split
        sizes = {STATE_KEY: len(ROBOT_NAMES), ENV_STATE_KEY: len(ENVIRONMENT_NAMES)} if state_split else {
            STATE_KEY: len(STATE_NAMES)}  # fmt: skip
        self.observation_space = gym.spaces.Dict(
            {key: gym.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32) for key, n in sizes.items()}
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4 if use_gripper else 3,), dtype=np.float32)
        # The software renderer spends most of its time on MuJoCo's 4096² shadow map; the GL context is
        # created at the first render(), so this must be set before it.
        self.env.unwrapped.model.vis.quality.shadowsize = 0
        self.env.unwrapped.model.vis.quality.offsamples = 0

    def flatten(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """FetchPush's goal dict -> {'agent_pos': observation ++ desired_goal} as float32; with `state_split`,
        {'agent_pos': its robot dims, 'environment_state': its block and goal dims}."""
        state = np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32)
        if self.state_split:
            return {STATE_KEY: state[ROBOT_DIMS], ENV_STATE_KEY: state[ENVIRONMENT_DIMS]}
        return {STATE_KEY: state}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.flatten(obs), {"is_success": False, "block_on_target": bool(info.get("is_success"))}

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != self.action_space.shape:
            raise LatentFBError(
                "action",
                f"shape {self.action_space.shape}",
                f"shape {action.shape}",
                "match the policy's action size with --env.use_gripper (false: 3-d, true: 4-d)",
            )
        if not self.use_gripper:
            action = np.append(action, np.float32(GRIPPER_CLOSED))
        obs, reward, terminated, truncated, info = self.env.step(action)
        on_target = bool(info["is_success"])
        info = {**info, "block_on_target": on_target, "is_success": on_target and (terminated or truncated)}
        return self.flatten(obs), reward, terminated, truncated, info


def make_fetch_push_env(
    seed: int | None = None,
    task: str = KNOWN_TASKS[0],
    episode_length: int = 50,
    use_gripper: bool = False,
    render_mode: str | None = "rgb_array",
    width: int = 256,
    height: int = 256,
    state_split: bool = False,
) -> FetchPushEnv:
    """Build one wrapped FetchPush env. With `seed`, its RNG is seeded (by a first reset).

    The gymnasium-robotics ids are registered here, not only at import, so that this also works as the
    factory of an AsyncVectorEnv worker (a fresh forkserver process).
    """
    import mujoco

    with contextlib.redirect_stderr(io.StringIO()):  # its import prints a notice on Adroit envs (unused) to stderr
        import gymnasium_robotics

    if tuple(int(p) for p in mujoco.__version__.split(".")[:2]) >= (3, 12):
        # gymnasium-robotics 1.4.2 compares joint types with MuJoCo enums that changed in 3.12.
        raise LatentFBError("mujoco", "a version below 3.12", mujoco.__version__, "pip install 'mujoco>=3.2,<3.12'")
    gym.register_envs(gymnasium_robotics)
    if render_mode is not None and not os.environ.get("DISPLAY"):
        # Headless: MuJoCo's default GLFW backend cannot render (lerobot-eval renders videos by default).
        os.environ.setdefault("MUJOCO_GL", "egl")
    base = gym.make(
        check_task(task),
        max_episode_steps=episode_length,
        render_mode=render_mode,
        width=width,
        height=height,
        disable_env_checker=True,
    )
    return seeded(FetchPushEnv(base, task=task, use_gripper=use_gripper, state_split=state_split), seed)


@EnvConfig.register_subclass("fetch_push")
@dataclass
class FetchPushEnvConfig(EnvConfig):
    """`--env.type=fetch_push`: the paper's FetchPush (28-d state, 3-d action, success at the end)."""

    task: str | None = KNOWN_TASKS[0]
    fps: int = 25  # FetchPush control step: 20 substeps x 0.002 s = 0.04 s
    episode_length: int = 50
    use_gripper: bool = False  # True: expose the full 4-d action (FetchPush ignores the gripper anyway)
    # True: observation.state = the 10 robot dims (ROBOT_NAMES), observation.environment_state = the 18 block and goal
    # dims (ENVIRONMENT_NAMES), as LeRobot's pusht splits agent_pos from the keypoints; ACT and Diffusion need it
    state_split: bool = False
    render_mode: str = "rgb_array"
    visualization_width: int = 256
    visualization_height: int = 256
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(3,)),
            STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(len(STATE_NAMES),)),
        }
    )
    features_map: dict[str, str] = field(default_factory=lambda: {ACTION: ACTION, STATE_KEY: OBS_STATE})

    def __post_init__(self):
        check_task(self.task)
        if self.episode_length < 1:
            raise LatentFBError("env.episode_length", "an integer >= 1", str(self.episode_length), "use 50")
        self.features[ACTION] = PolicyFeature(type=FeatureType.ACTION, shape=(self.action_dim,))
        if self.state_split:
            self.features[STATE_KEY] = PolicyFeature(type=FeatureType.STATE, shape=(len(ROBOT_NAMES),))
            self.features[ENV_STATE_KEY] = PolicyFeature(type=FeatureType.ENV, shape=(len(ENVIRONMENT_NAMES),))
            self.features_map[ENV_STATE_KEY] = OBS_ENV_STATE

    @property
    def action_dim(self) -> int:
        return 4 if self.use_gripper else 3

    @property
    def feature_names(self) -> dict[str, list[str]]:
        """Per-dimension names for the dataset features (keys as in `features_map` values)."""
        if self.state_split:
            return {OBS_STATE: ROBOT_NAMES, OBS_ENV_STATE: ENVIRONMENT_NAMES, ACTION: ACTION_NAMES[: self.action_dim]}
        return {OBS_STATE: list(STATE_NAMES), ACTION: ACTION_NAMES[: self.action_dim]}

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "episode_length": self.episode_length,
            "use_gripper": self.use_gripper,
            "render_mode": self.render_mode,
            "width": self.visualization_width,
            "height": self.visualization_height,
            "state_split": self.state_split,
        }

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{'fetch_push': {0: VectorEnv}}, the single-task shape lerobot-eval iterates over."""
        return single_task_vector_env(self.type, make_fetch_push_env, self.gym_kwargs, n_envs, use_async_envs)
