"""Why a LatentFB seed collapses on FetchPush, read off the trained network without rollouts, at the mean latent.

A FetchPush episode succeeds only if the block stays at the goal, so the policy must stop pushing there. The expert
does (`envs.experts.FetchPushExpert`: it holds within 2 cm, and re-approaches from the far side when the block
overshoots). A skill's law K_c(g_c − z) would stop too if its goal g_c sat where the push ends; if it does not, only
the switcher can stop the push, by handing over to another skill in a region that is a few % of the demo frames.
Two signals on held-out demo frames, each a function of one trained model:

- the past-goal probe: the held-out frames where the expert pushes, moved along their block→goal line so that the
  block sits `PROBE_OFFSETS` from the goal (−3 cm before, at, +3 cm past it; gripper and block moved together, every
  relative dimension kept): the executed action (Algorithm 1 at z = μ(o)) and the push skill's action, along the
  push direction u, in the env's action units. The expert's is ≤ 0 past the goal;
- the near-goal switch miss rate: of the held-out frames with the block within `NEAR_GOAL` of the goal where the
  expert re-approaches (mode approach: it gets behind the block again, climbing over it where the block is in the
  way), the fraction where the switcher executes the push skill. (Where it holds, the block is at the goal.)

Three more need no task knowledge, so a training run could log them (`switch_signals`): how often the switcher's
argmax p(δ|μ(o)) differs from the posterior's argmax q(δ|μ(o),u) on the demo's own actions, on every frame, on the
frames where the posterior's skill changes from the episode's previous frame (the demo's decisions), and on the
frames whose posterior skill is rare (`RARE_SHARE`).

The push skill is the skill argmax p(δ|μ(o)) executes most often on the held-out push frames. `auroc` says how well
a signal separates the collapsed models (`paired.collapse_summary`'s definition) from the others.
"""

from dataclasses import dataclass

import numpy as np
import torch
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_latentfb.envs.experts import FetchPushExpert
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import LoadedPolicy

RARE_SHARE = 0.05  # a skill is rare on a set of frames when the posterior picks it on fewer than 5% of them
PROBE_OFFSETS = (-0.03, 0.0, 0.03)  # m along the push direction, from the goal
NEAR_GOAL = 0.05  # m: the env's success threshold
GRIP, BLOCK, GOAL = slice(0, 2), slice(3, 5), slice(25, 27)  # xy of the gripper, the block, the goal (28-d state)


@dataclass
class ExpertFrames:
    """Held-out raw 28-d FetchPush states and the expert's mode at each (`FetchPushExpert.mode`)."""

    states: np.ndarray  # (N, 28) float32
    modes: np.ndarray  # (N,) str
    actions: np.ndarray | None = None  # (N, A) the demo's actions, in (episode, frame) order with `episodes`
    episodes: np.ndarray | None = None  # (N,) episode index of each frame

    @classmethod
    def of(cls, states: np.ndarray, actions: np.ndarray | None = None, episodes: np.ndarray | None = None,
           expert: FetchPushExpert | None = None) -> "ExpertFrames":  # fmt: skip
        states = np.asarray(states, dtype=np.float32)
        if states.ndim != 2 or states.shape[1] != 28:
            raise LatentFBError("states", "(N, 28) FetchPush states (the paper's order)", str(states.shape),
                                "pass observation.state rows of a fetch_push dataset without state_split")  # fmt: skip
        rows = [None if x is None else len(x) for x in (actions, episodes)]
        if rows != [None, None] and rows != [len(states)] * 2:
            raise LatentFBError("actions/episodes", f"both or neither, one row per state ({len(states)})",
                                f"{rows[0]} / {rows[1]} rows",
                                "pass the dataset's action and episode_index columns in the states' order")  # fmt: skip
        expert = expert or FetchPushExpert()
        actions = None if actions is None else np.asarray(actions, dtype=np.float32)
        return cls(states, np.array([expert.mode(s) for s in states]), actions, episodes)


def push_direction(states: np.ndarray) -> np.ndarray:
    """(N, 2) unit block→goal direction u of each state (xy)."""
    to_goal = states[:, GOAL] - states[:, BLOCK]
    return to_goal / np.linalg.norm(to_goal, axis=1, keepdims=True)


def moved_along_line(states: np.ndarray, offset: float, u: np.ndarray) -> np.ndarray:
    """`states` with gripper and block translated together (xy) so the block lies `offset` m past the goal along
    each state's push direction `u` (its block→goal direction before the move: past the goal, the block→goal
    direction of the moved state points back); everything relative (block − gripper, velocities) and the goal kept."""
    shift = states[:, GOAL] + offset * u - states[:, BLOCK]
    moved = states.copy()
    moved[:, GRIP] += shift
    moved[:, BLOCK] += shift
    return moved


def check_diagnosable(loaded: LoadedPolicy) -> None:
    """A LatentFBError unless the checkpoint is a state-only P skill head on one frame (each state is read alone)."""
    config = loaded.policy.config
    if not config.has_skills or config.state_keys != [OBS_STATE] or config.image_keys or config.uses_task:
        raise LatentFBError("policy", "a state-only skill head on observation.state (latentfb, mdn_fb, mdn)",
                            f"head {config.head!r}, inputs {sorted(config.input_features)}",
                            "diagnose a FetchPush skill model trained on the 28-d state")  # fmt: skip
    if config.controller != "p" or config.n_obs_steps != 1:
        raise LatentFBError("policy.controller", "the P law on one frame (each state is read alone)",
                            f"controller {config.controller!r}, n_obs_steps {config.n_obs_steps}",
                            "diagnose a controller=p, n_obs_steps=1 checkpoint")  # fmt: skip


@torch.no_grad()
def skill_actions(loaded: LoadedPolicy, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At z = μ(o) of each raw state: (the executed skill argmax p(δ|z) (N,), every skill's mean action in the env's
    units (N, C, A), through the checkpoint's own postprocessor)."""
    check_diagnosable(loaded)
    model = loaded.policy.acting
    batch = loaded.preprocessor({OBS_STATE: torch.from_numpy(np.asarray(states, dtype=np.float32))})
    z = model.head.encoder(model.features(batch)[1])
    log_prior, means, _ = model.head.components(z)
    n, c, a = means.shape
    raw = loaded.postprocessor(means.reshape(n * c, a)).reshape(n, c, a)
    return log_prior.argmax(-1).cpu().numpy(), raw.cpu().numpy()


@torch.no_grad()
def switcher_and_posterior(loaded: LoadedPolicy, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, ...]:
    """At z = μ(o): the switcher's argmax p(δ|z) and the posterior's argmax q(δ|z,u) on the demo's actions (N,) each
    (`SkillHead.infer`, actions normalised by the checkpoint's own preprocessor)."""
    check_diagnosable(loaded)
    batch = loaded.preprocessor({OBS_STATE: torch.from_numpy(states), ACTION: torch.from_numpy(actions)})
    model = loaded.policy.acting
    inference = model.head.infer(model.features(batch)[1], batch[ACTION], sample_latent=False)
    return inference.skill_prior.argmax(-1).cpu().numpy(), inference.skill_posterior.argmax(-1).cpu().numpy()


def switch_signals(prior: np.ndarray, posterior: np.ndarray, episodes: np.ndarray) -> dict[str, float | None]:
    """The module docstring's task-free signals from the switcher's and the posterior's skill per frame (frames in
    (episode, frame) order): the miss rate (switcher ≠ posterior) on all frames, on the frames where the posterior's
    skill changes within an episode, and on the frames whose posterior skill is rare (None where a set is empty)."""
    miss = prior != posterior
    changes = np.r_[False, (posterior[1:] != posterior[:-1]) & (episodes[1:] == episodes[:-1])]
    rare = np.bincount(posterior)[posterior] < RARE_SHARE * len(posterior)
    rate = lambda where: float(miss[where].mean()) if where.any() else None  # noqa: E731
    return {"all": rate(np.ones_like(miss)), "changes": rate(changes), "rare": rate(rare)}


def diagnose(loaded: LoadedPolicy, frames: ExpertFrames) -> dict:
    """The module docstring's signals of one model on `frames`: its push skill and how often the push frames pick
    it, the probe's actions along u per offset (means over the push frames: the executed one, the push skill's, and
    how often the push skill is the executed one), and the near-goal miss rate (None without such frames)."""
    push = frames.modes == "push"
    near = np.linalg.norm(frames.states[:, GOAL] - frames.states[:, BLOCK], axis=1) < NEAR_GOAL
    again = near & (frames.modes == "approach")
    if not push.any():
        raise LatentFBError("frames", "held-out frames where the expert pushes", f"none of {len(push)}",
                            "pass more held-out episodes")  # fmt: skip
    chosen, _ = skill_actions(loaded, frames.states[push])
    push_skill = int(np.bincount(chosen).argmax())
    probe, u = {}, push_direction(frames.states[push])
    for offset in PROBE_OFFSETS:
        moved = moved_along_line(frames.states[push], offset, u)
        executed, means = skill_actions(loaded, moved)
        rows = np.arange(len(moved))
        along = lambda actions: float(np.mean(np.sum(actions[:, :2] * u, axis=1)))  # noqa: E731
        probe[f"{offset:+.2f}"] = {"executed": along(means[rows, executed]), "push_skill": along(means[:, push_skill]),
                                   "push_skill_executed": float(np.mean(executed == push_skill))}  # fmt: skip
    executed_near = skill_actions(loaded, frames.states[again])[0] if again.any() else None
    return {
        "push_skill": push_skill,
        "push_frames": int(push.sum()),
        "push_skill_share": float(np.mean(chosen == push_skill)),
        "probe": probe,
        "near_goal_frames": int(again.sum()),
        "near_goal_miss_rate": None if executed_near is None else float(np.mean(executed_near == push_skill)),
        **({} if frames.actions is None else {"switch_miss": switch_signals(
            *switcher_and_posterior(loaded, frames.states, frames.actions), frames.episodes)}),
    }  # fmt: skip


def auroc(scores: np.ndarray, positive: np.ndarray) -> float | None:
    """P(score of a random positive > score of a random negative), ties counted ½ (the Mann–Whitney U over
    n₊·n₋); None without both classes."""
    s, y = np.asarray(scores, dtype=np.float64), np.asarray(positive, dtype=bool)
    pos, neg = s[y], s[~y]
    if not pos.size or not neg.size:
        return None
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (pos.size * neg.size))


def youden_threshold(scores: np.ndarray, positive: np.ndarray) -> tuple[float, float, float] | None:
    """The cut t that best separates positives (flagged: score > t) from negatives by Youden's J = TPR − FPR,
    among the midpoints between consecutive distinct scores (the lowest such midpoint on ties): (t, TPR, FPR); None
    without both classes or with one distinct score."""
    s, y = np.asarray(scores, dtype=np.float64), np.asarray(positive, dtype=bool)
    values = np.unique(s)
    if y.all() or not y.any() or len(values) < 2:
        return None
    cuts = (values[1:] + values[:-1]) / 2
    rates = [(float(np.mean(s[y] > t)), float(np.mean(s[~y] > t))) for t in cuts]
    best = int(np.argmax([tpr - fpr for tpr, fpr in rates]))
    return float(cuts[best]), *rates[best]
