"""MetaWorld with its full 39-d state and no rendering: the LeRobot env config `metaworld_state`.

Why this exists: LeRobot's own `--env.type=metaworld` gives a policy only `agent_pos` = the first 4 dims of
MetaWorld's state (hand position and gripper) plus a 480² camera, and its obs_type="state" raises
NotImplementedError. A state + language policy needs the object and goal positions, and rendering is what
makes MetaWorld slow on a CPU (~10 steps/s at 480² against ~1000+ without). `metaworld_state` subclasses
LeRobot's gym env, changing only the observation (the raw 39-d state as float32 under `agent_pos`, which
LeRobot's preprocess_observation maps to `observation.state`), so the task description, success,
termination on success and auto-reset are LeRobot's.

`--env.task` takes what LeRobot's takes (comma-separated task names and difficulty groups of its
metaworld_config.json) plus the group `mt10` (MetaWorld's MT10 benchmark set).

`--env.image_size=N` adds LeRobot's camera (corner2, flipped upright as LeRobot flips it) rendered by MuJoCo at N²
without shadows or anti-aliasing, and `--env.state=agent_pos` keeps only LeRobot's 4 state dims: together they are
LeRobot's metaworld observation at a size a CPU can train and evaluate (LeRobot renders 480² with shadows, 2–4
steps/s here). Collection and evaluation both render through this env, so the pixels a policy trains on are the
pixels it is evaluated on.
"""

from __future__ import annotations

import functools
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.envs.metaworld import DIFFICULTY_TO_TASKS, TASK_DESCRIPTIONS, MetaworldEnv
from lerobot.envs.utils import _LazyAsyncVectorEnv
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

from lerobot_latentfb.errors import LatentFBError

STATE_KEY = "agent_pos"  # raw key that LeRobot's preprocess_observation maps to observation.state
IMAGE_KEY = "pixels"  # raw key that LeRobot's preprocess_observation maps to observation.image
STATE_DIM = 39
STATE_DIMS = {"full": STATE_DIM, "agent_pos": 4}  # --env.state: the whole state, or LeRobot's hand xyz + gripper
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
MT10 = (
    "reach-v3",
    "push-v3",
    "pick-place-v3",
    "door-open-v3",
    "drawer-open-v3",
    "drawer-close-v3",
    "button-press-topdown-v3",
    "peg-insert-side-v3",
    "window-open-v3",
    "window-close-v3",
)
TASK_GROUPS: dict[str, list[str]] = {**DIFFICULTY_TO_TASKS, "mt10": list(MT10)}


def _frame_names(prefix: str) -> list[str]:
    """MetaWorld's 18-d frame: hand xyz, gripper opening, then position and quaternion of two objects."""
    names = [*(f"hand_{a}" for a in "xyz"), "gripper_distance"]
    for obj in ("obj1", "obj2"):  # obj2 is zero-padded in tasks with one object
        names += [*(f"{obj}_{a}" for a in "xyz"), *(f"{obj}_quat_{i}" for i in range(4))]
    return [f"{prefix}{n}" for n in names]


# The 39-d state: the current frame, the previous frame (MetaWorld's frame stacking) and the goal position.
STATE_NAMES = [*_frame_names(""), *_frame_names("prev_"), *(f"goal_{a}" for a in "xyz")]


def resolve_tasks(task: str | None, groups: dict[str, list[str]] = TASK_GROUPS) -> dict[str, list[str]]:
    """{group: task names} for a comma-separated list of task names and `groups` keys, as LeRobot's
    create_metaworld_envs reads it (a task name is its own group); LatentFBError for an unknown name.

    LeRobot accepts a `metaworld-` prefix on task names (its env strips it), so this does too.
    """
    items = [t.strip() for t in (task or "").split(",") if t.strip()]
    resolved = {item: groups.get(item, [item.replace("metaworld-", "")]) for item in items}
    unknown = [name for names in resolved.values() for name in names if name not in TASK_DESCRIPTIONS]
    if not items or unknown:
        raise LatentFBError(
            "env.task",
            f"comma-separated MetaWorld task names (e.g. push-v3) or groups {sorted(groups)}",
            repr(task) if not items else f"unknown task(s) {unknown}",
            "pass --env.task=push-v3 or --env.task=mt10",
        )
    return resolved


@functools.cache
def mt1_benchmark(task: str) -> Any:
    """`metaworld.MT1(task, seed=42)`, which LeRobot's env builds anew for every env it makes: it samples 50 task
    variations and takes seconds, while the env itself takes a fraction of one. It is deterministic (seed 42), so
    one per process and task serves every env; evaluations build a vector env per task and noise scale."""
    import metaworld

    return metaworld.MT1(task, seed=42)


class MetaworldStateEnv(MetaworldEnv):
    """LeRobot's MetaWorld gym env with the full 39-d float32 state under `agent_pos` (or its first 4 dims) and no
    camera, or a camera rendered at `image_size`² under `pixels`."""

    def __init__(self, task: str, episode_length: int = 500, image_size: int = 0, state: str = "full"):
        # obs_type="state" raises in LeRobot's __init__; its pixel observation space is replaced below.
        size = image_size or 480
        super().__init__(task=task, obs_type="pixels_agent_pos", render_mode="rgb_array", observation_width=size,
                         observation_height=size)  # fmt: skip
        self._max_episode_steps = episode_length  # what lerobot-eval's rollout reads as its step limit
        self.obs_type = "state"
        self.image_size, self.state_dim = image_size, STATE_DIMS[state]
        spaces = {STATE_KEY: gym.spaces.Box(-np.inf, np.inf, shape=(self.state_dim,), dtype=np.float32)}
        if image_size:
            spaces[IMAGE_KEY] = gym.spaces.Box(0, 255, shape=(image_size, image_size, 3), dtype=np.uint8)
        self.observation_space = gym.spaces.Dict(spaces)

    def _ensure_env(self) -> None:
        """LeRobot's `_ensure_env` line for line, but with the MT1 benchmark of the task built once per process."""
        if self._env is not None:
            return
        mt1 = mt1_benchmark(self._env_name)
        size = {"width": self.observation_width, "height": self.observation_height}  # LeRobot's: MetaWorld's 480
        env = mt1.train_classes[self._env_name](render_mode="rgb_array", camera_name=self.camera_name, **size)
        env.set_task(mt1.train_tasks[0])
        if self.camera_name == "corner2":
            env.model.cam_pos[2] = [0.75, 0.075, 0.7]
        env.reset()
        env._freeze_rand_vec = False  # as LeRobot: reset(seed) randomises the object and goal positions
        env.seeded_rand_vec = True
        disable_shadows(env.model)  # render() still works on demand (lerobot-eval's videos)
        self._env = env

    def _format_raw_obs(self, raw_obs: np.ndarray) -> dict[str, np.ndarray]:
        obs = {STATE_KEY: np.asarray(raw_obs[: self.state_dim], dtype=np.float32)}
        if self.image_size:
            obs[IMAGE_KEY] = np.ascontiguousarray(self.render())  # LeRobot's render: corner2 flipped upright
        return obs


def disable_shadows(model: Any) -> None:
    """Software (EGL/llvmpipe) rendering spends most of its time on MuJoCo's 4096² shadow map and
    multisampling: turning both off took MetaWorld at 480² from 1.6 to 15 steps/s. Must run before the first
    render, which creates the GL context from these settings. It changes the pixels (no shadows, no
    anti-aliasing), so frames rendered this way differ from lerobot-eval's default ones."""
    model.vis.quality.shadowsize = 0
    model.vis.quality.offsamples = 0


def create_state_envs(
    task: str, n_envs: int, use_async: bool, episode_length: int = 500, image_size: int = 0, state: str = "full"
) -> dict[str, dict[int, gym.vector.VectorEnv]]:
    """{group: {task_id: VectorEnv of n_envs MetaworldStateEnv}}, mirroring LeRobot's create_metaworld_envs
    (which hard-codes its own env class): sync envs, or a lazily started AsyncVectorEnv per task."""
    if n_envs < 1:
        raise LatentFBError("n_envs", "an integer >= 1", str(n_envs), "pass --eval.batch_size=1 or more")
    out: dict[str, dict[int, gym.vector.VectorEnv]] = defaultdict(dict)
    for group, names in resolve_tasks(task).items():
        for task_id, name in enumerate(names):
            # A partial of a class pickles by reference into forkserver workers.
            env = functools.partial(MetaworldStateEnv, task=name, episode_length=episode_length,
                                    image_size=image_size, state=state)  # fmt: skip
            fns = [env] * n_envs
            lazy_async = use_async and n_envs > 1
            out[group][task_id] = _LazyAsyncVectorEnv(fns) if lazy_async else gym.vector.SyncVectorEnv(fns)
    return dict(out)


@EnvConfig.register_subclass("metaworld_state")
@dataclass
class MetaworldStateEnvConfig(EnvConfig):
    """`--env.type=metaworld_state`: MetaWorld tasks with the full 39-d state, 4-d actions, no rendering; or with a
    small camera and LeRobot's 4 state dims (`image_size`, `state`)."""

    task: str | None = "push-v3"
    fps: int = 80  # LeRobot's metaworld config and env metadata
    # Step limit of an episode. 500 is what LeRobot's metaworld env runs (MetaWorld's max_path_length; its config's
    # own episode_length field is not read by the env). Shorter limits are for smoke runs.
    episode_length: int = 500
    image_size: int = 0  # side of the camera frame (LeRobot's corner2 camera); 0 = no camera, no rendering
    state: str = "full"  # full: the 39-d state | agent_pos: its first 4 dims, what LeRobot's metaworld env gives
    features: dict[str, PolicyFeature] = field(default_factory=dict)  # from image_size and state (__post_init__)
    features_map: dict[str, str] = field(default_factory=lambda: {ACTION: ACTION, STATE_KEY: OBS_STATE,
                                                                  IMAGE_KEY: OBS_IMAGE})  # fmt: skip

    def __post_init__(self):
        resolve_tasks(self.task)
        if not isinstance(self.episode_length, int) or not 1 <= self.episode_length <= 500:
            raise LatentFBError("env.episode_length", "an integer in [1, 500] (MetaWorld stops every episode at 500)",
                                repr(self.episode_length), "pass --env.episode_length=500")  # fmt: skip
        if not isinstance(self.image_size, int) or not (self.image_size == 0 or 8 <= self.image_size <= 480):
            raise LatentFBError("env.image_size", "0 (no camera) or a frame side in [8, 480]", repr(self.image_size),
                                "pass --env.image_size=64, or 0 for the state alone")  # fmt: skip
        if self.state not in STATE_DIMS:
            raise LatentFBError("env.state", f"one of {list(STATE_DIMS)}", repr(self.state),
                                "pass --env.state=full (39-d) or agent_pos (4-d, with a camera)")  # fmt: skip
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(ACTION_NAMES),)),
            STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIMS[self.state],)),
        }
        if self.image_size:
            self.features[IMAGE_KEY] = PolicyFeature(type=FeatureType.VISUAL,
                                                     shape=(self.image_size, self.image_size, 3))  # fmt: skip

    @property
    def feature_names(self) -> dict[str, list[str]]:
        """Per-dimension names for the dataset features (keys as in `features_map` values)."""
        return {OBS_STATE: STATE_NAMES[: STATE_DIMS[self.state]], ACTION: list(ACTION_NAMES)}

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {}

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        return create_state_envs(self.task, n_envs, use_async_envs, self.episode_length, self.image_size, self.state)
