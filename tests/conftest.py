"""Shared fixtures: small policy configs and a tiny dataset of a known switching system."""

import importlib
import json
import os
import signal
import subprocess
import sys
import tomllib
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import psutil
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

HEADS = ["latentfb", "mdn_fb", "mdn", "bc"]
STATE_DIM, ACTION_DIM = 28, 3  # FetchPush sizes


def small_config(
    head: str = "latentfb", state_dim: int = STATE_DIM, action_dim: int = ACTION_DIM, **overrides
) -> LatentFBConfig:
    kwargs = dict(
        head=head,
        n_skills=5,
        latent_dim=4,
        hidden_dims=(32, 32),
        n_latent_samples=3,
        # The paper's ELBO (weights 1), lr and Algorithm 1 with the mean z, pinned: these tests check the
        # equations and the execution paths, not the shipped head defaults (HEAD_DEFAULTS, tested on their own).
        recon_weight=1.0,
        kl_z_weight=1.0,
        sample_latent=False,
        sample_action=False,
        skill_persistence=0.0,
        optimizer_lr=1e-4,
        device="cpu",
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (state_dim,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (action_dim,))},
    )
    kwargs.update(overrides)
    return LatentFBConfig(**kwargs)


def lerobot_eval(ckpt: Path, output_dir: Path, *flags: str, timeout: int = 600) -> dict:
    """A real `lerobot-eval` subprocess on CPU with sync envs; returns its eval_info.json."""
    cmd = [str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={ckpt}", "--policy.device=cpu",
           "--eval.use_async_envs=false", f"--output_dir={output_dir}", *flags]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads((output_dir / "eval_info.json").read_text())


SCRIPTS = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["scripts"]


@dataclass
class CommandResult:
    code: int | str | None  # the exit code, or the message `sys.exit` got (None: the command returned)
    stdout: str
    stderr: str  # with the exit message appended, as a fresh process would print it

    @property
    def failed(self) -> bool:
        return self.code not in (0, None)


@pytest.fixture
def command(monkeypatch, capsys):
    """`command(name, *args)`: a latentfb-* console script run in THIS process, through the entry function its
    console wrapper calls with `sys.argv` as the wrapper sets it: the same parsing, error guard and exit message as
    the installed command, without a second torch + LeRobot import (~10 s a call on 2 cores). An exception the
    command does not turn into an exit propagates, so a traceback a user would see fails the test."""

    def run(name: str, *args: str) -> CommandResult:
        module, function = SCRIPTS[name].split(":")
        monkeypatch.setattr(sys, "argv", [name, *args])
        capsys.readouterr()
        try:
            getattr(importlib.import_module(module), function)()
            code = None
        except SystemExit as exit_:
            code = exit_.code
        out = capsys.readouterr()
        return CommandResult(code, out.out, out.err + (f"{code}\n" if isinstance(code, str) else ""))

    return run


def lerobot_train_here(*args: str) -> None:
    """LeRobot's `lerobot-train` main in this process (its parser, trainer and checkpoint writer), for fixtures that
    need checkpoints rather than the command's process: `tests/test_lerobot_train.py` runs it as a subprocess."""
    from lerobot.scripts import lerobot_train

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", ["lerobot-train", *args])
        lerobot_train.main()


def lerobot_train_switching(root: Path, out: Path, steps: int, *policy_args: str) -> Path:
    """`lerobot_train_here` of latentfb on the switching dataset at `root` with `policy_args`, a checkpoint at its last
    step only; returns that checkpoint's folder (out/checkpoints/last)."""
    lerobot_train_here(
        "--policy.type=latentfb", "--policy.device=cpu", "--policy.n_skills=3", *policy_args,
        "--dataset.repo_id=local/switching", f"--dataset.root={root}", f"--output_dir={out}", f"--steps={steps}",
        "--batch_size=16", f"--save_freq={steps}", "--log_freq=2", "--num_workers=0", "--wandb.enable=false",
    )  # fmt: skip
    return out / "checkpoints" / "last"


PIPE_READ_TIMEOUT = 30  # s: reading a killed run's pipes


def run_once(cmd: list[str], env: dict[str, str], timeout: float) -> subprocess.CompletedProcess | str:
    """`cmd` run to its end, or, if it hung past `timeout` seconds, the end of its stderr: then every process it
    started is killed, so nothing it started outlives the test.

    Its descendants are killed one by one before its process group: torchrun's ranks run in sessions of their own,
    and a rank that survived kept the run's pipes open, so reading them blocked the test for good (a fresh-clone CI
    run here, where a torchrun rank had hung in gloo; the project's CI once ran into its 5400 s limit at 98%). The
    pipes are then read for a bounded time only."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)  # fmt: skip
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        try:
            for child in psutil.Process(proc.pid).children(recursive=True):
                child.kill()
        except psutil.NoSuchProcess:
            pass  # it ended just now: its group is killed below all the same
        os.killpg(proc.pid, signal.SIGKILL)
        try:
            return proc.communicate(timeout=PIPE_READ_TIMEOUT)[1][-2000:]
        except subprocess.TimeoutExpired:
            return f"(no output: a process outside the run's group kept its pipes open past {PIPE_READ_TIMEOUT} s)"
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def run_rerun_once(cmd: list[str], env: dict[str, str], timeout: float, what: str,
                   clean: Callable[[], None]) -> subprocess.CompletedProcess:  # fmt: skip
    """`run_once`; a hang is rerun once (after `clean()`), with a warning holding the hung run's output; a second
    hang fails the test. For launchers whose own processes can hang (gloo ranks, a Ray cluster): the code under test
    finished in every rerun seen."""
    result = run_once(cmd, env, timeout)
    if isinstance(result, str):
        warnings.warn(f"{what} hung for {timeout} s, rerun; its stderr ended:\n{result}", stacklevel=2)
        clean()
        result = run_once(cmd, env, timeout)
        assert not isinstance(result, str), f"{what} hung twice; its stderr ended:\n{result}"
    return result


def exception_chain(error: BaseException) -> str:
    """Every message of an exception and of the ones it was raised from or during: what the user reads in the
    traceback of a command that wraps a config error (LeRobot's plugin loader re-raises draccus's)."""
    messages = []
    while error is not None:
        messages.append(f"{type(error).__name__}: {error}")
        error = error.__cause__ or error.__context__
    return "\n".join(messages)


def small_policy(head: str = "latentfb", **overrides) -> LatentFBPolicy:
    torch.manual_seed(0)
    return LatentFBPolicy(small_config(head, **overrides))


def adam_steps(policy: LatentFBPolicy, batch: dict, steps: int, lr: float = 1e-3) -> None:
    """`steps` full-batch Adam steps of the policy's own loss on `batch`."""
    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    for _ in range(steps):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()


def random_batch(batch_size: int = 8, state_dim: int = STATE_DIM, with_action: bool = True) -> dict:
    batch = {"observation.state": torch.randn(batch_size, state_dim)}
    if with_action:
        batch["action"] = torch.randn(batch_size, ACTION_DIM)
    return batch


@pytest.fixture(scope="session")
def switching_dataset(tmp_path_factory):
    """20 episodes of the known 2-D switching system as a real local LeRobotDataset."""
    from lerobot_latentfb.datasets import switching_system, writer

    root = tmp_path_factory.mktemp("data") / "switching"
    writer.write_episodes(root, "local/switching", 10, switching_system.episodes(20, seed=0))
    return root
