"""README.md and docs/*.md: what a reader follows works as written.

Checked:
- every relative markdown link (`[text](path)`, `![alt](path)`) resolves to a file or folder of the checkout; http(s)
  and mailto links and pure `#anchors` are skipped, and a link's own `#anchor` is not checked;
- README.md is at most 250 lines;
- every block marked "rendered by" re-renders byte-identically from the committed files it names
  (`reports/docs_blocks.py`), and the README's and config.md's blocks are there;
- every `lerobot-train`, `lerobot-eval` and `latentfb-*` command line in a fenced bash block parses in-process, as
  the command parses it: LeRobot's `parser.wrap` logic (path fields, `--config_path`, plugins) for the commands that
  use it, draccus through `scripts/cli.parse` for the others. An unknown flag, a value of the wrong type, an unknown
  `--policy.type`/`--env.type` and every check in the configs' `__post_init__` fail it. `...` stands for flags left
  out and `[--flag=value]` for an optional flag (both parsed without the brackets or dots);
- the README's Python API snippet runs (on the committed fixture checkpoint) and gives a (1, A) action.

Not checked: that paths, datasets or checkpoints exist (a `--policy.path` checkpoint is not read: its config is
stubbed with a default LatentFBConfig plus the `--policy.*` overrides beside it); that an env's simulator package
is installed; `TrainPipelineConfig.validate()` (the dataset and hub checks lerobot-train runs after parsing);
anything a command does after parsing (a flag whose file must exist at parse time, latentfb-push's
`--eval_path`, is named in prose, not in a bash block); commands in inline `code` spans or in other languages' blocks
(`make`, `pip`, `torchrun ...` are not parsed).
"""

import re
import shlex
import sys
import time
from pathlib import Path

import pytest

from lerobot_latentfb.reports import docs_blocks

ROOT = Path(__file__).parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def rel(page: Path) -> str:
    return str(page.relative_to(ROOT))


def links(text: str) -> list[str]:
    """The link targets of a page, outside fenced code blocks."""
    return LINK.findall(FENCE.sub("", text))


def broken_links(page: Path) -> list[str]:
    bad = []
    for target in links(page.read_text()):
        if target.startswith(("http://", "https://", "mailto:", "#")):
            continue
        path = target.split("#", 1)[0]
        if not (page.parent / path).exists():
            bad.append(target)
    return bad


def test_docs_pages_exist():
    names = {p.name for p in PAGES if p.parent.name == "docs"}
    assert {"model.md", "own_data.md", "config.md", "lerobot.md", "robustness.md", "benchmarks.md",
            "statistics.md", "decisions.md"} <= names  # fmt: skip


@pytest.mark.parametrize("page", PAGES, ids=rel)
def test_relative_links_resolve(page):
    assert broken_links(page) == []


def test_a_broken_link_is_found(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("[ok](page.md) [web](https://example.org) [anchor](#x) [gone](missing.md#y)\n")
    assert broken_links(page) == ["missing.md#y"]


def test_readme_fits_in_250_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


@pytest.mark.parametrize("page", PAGES, ids=rel)
def test_rendered_blocks_are_current(page):
    text = page.read_text()
    assert docs_blocks.render_page(text, ROOT) == text, (
        f"{rel(page)} has a stale rendered block: run `python -m lerobot_latentfb.reports.docs_blocks`"
    )


def test_the_rendered_blocks_are_there():
    assert docs_blocks.blocks((ROOT / "README.md").read_text()) == ["which-head"]
    assert docs_blocks.blocks((ROOT / "docs" / "config.md").read_text()) == ["config-fields"]


def test_a_stale_block_is_found():
    begin, end = docs_blocks.marker("which-head", docs_blocks.HEADLINE)
    stale = f"intro\n{begin}\n| an old table |\n{end}\nafter\n"
    fresh = docs_blocks.render_page(stale, ROOT)
    assert fresh != stale and fresh.startswith("intro\n") and fresh.endswith(f"{end}\nafter\n")
    assert docs_blocks.render_page(fresh, ROOT) == fresh


# --- command lines --------------------------------------------------------------------------------------------------


def command_lines(text: str) -> list[list[str]]:
    """Each `lerobot-*` / `latentfb-*` command of the page's bash blocks as its argv (continuations joined, comments
    dropped, `...` removed, `[--optional=flag]` unbracketed)."""
    commands = []
    for lang, body in FENCE.findall(text):
        if lang not in ("bash", "sh", "shell"):
            continue
        for line in body.replace("\\\n", " ").splitlines():
            argv = shlex.split(line, comments=True)
            if not argv or not argv[0].startswith(("lerobot-", "latentfb-")):
                continue
            argv = [a[1:-1] if a.startswith("[--") and a.endswith("]") else a for a in argv if a != "..."]
            commands.append(argv)
    return commands


def all_commands() -> list[tuple[str, list[str]]]:
    return [(rel(page), argv) for page in PAGES for argv in command_lines(page.read_text())]


def wrapped(config_class: type, argv: list[str], monkeypatch) -> object:
    """Parse as LeRobot's `parser.wrap()` does for a command whose main takes `config_class`."""
    from lerobot.configs import parser

    def capture(cfg: config_class):  # noqa: ANN202 (parser.wrap reads the annotation)
        return cfg

    capture.__annotations__ = {"cfg": config_class}
    monkeypatch.setattr(sys, "argv", argv)
    return parser.wrap()(capture)()


def parse_command(argv: list[str], monkeypatch) -> object:
    """`argv` parsed by its command's own config class; SystemExit or an exception where the command would refuse it."""
    import draccus
    from lerobot.configs.eval import EvalPipelineConfig
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    import lerobot_latentfb  # noqa: F401  (the latentfb policy type and the env types)
    from lerobot_latentfb.configuration_latentfb import LatentFBConfig
    from lerobot_latentfb.scripts import cli, collect
    from lerobot_latentfb.scripts.bench import BenchConfig
    from lerobot_latentfb.scripts.frechet import FrechetConfig
    from lerobot_latentfb.scripts.lasa_data import LasaDataConfig
    from lerobot_latentfb.scripts.push import PushConfig
    from lerobot_latentfb.scripts.robustness import RobustnessConfig
    from lerobot_latentfb.scripts.select_checkpoint import SelectConfig
    from lerobot_latentfb.scripts.skills import SkillsConfig
    from lerobot_latentfb.scripts.stability import StabilityConfig
    from lerobot_latentfb.scripts.writing_data import WritingDataConfig

    register_third_party_plugins()

    def from_pretrained(cls, pretrained_name_or_path, *, cli_overrides=None, **kwargs):
        return draccus.parse(LatentFBConfig, args=list(cli_overrides or []))  # the checkpoint is not read

    monkeypatch.setattr(PreTrainedConfig, "from_pretrained", classmethod(from_pretrained))
    name, args = argv[0], argv[1:]
    lerobot_wrapped = {"lerobot-train": TrainPipelineConfig, "lerobot-eval": EvalPipelineConfig,
                       "latentfb-robustness": RobustnessConfig, "latentfb-select": SelectConfig,
                       "latentfb-frechet": FrechetConfig}  # fmt: skip
    drafted = {"latentfb-bench": BenchConfig, "latentfb-lasa-data": LasaDataConfig, "latentfb-push": PushConfig,
               "latentfb-skills": SkillsConfig, "latentfb-stability": StabilityConfig,
               "latentfb-writing-data": WritingDataConfig}  # fmt: skip
    if name in lerobot_wrapped:
        return wrapped(lerobot_wrapped[name], argv, monkeypatch)
    if name == "latentfb-collect":
        return collect.parse(args)
    if name in drafted:
        return cli.parse(drafted[name], args)
    raise AssertionError(f"{name}: a command this test does not know; add it to parse_command")


def test_every_console_script_is_known():
    """Every `lerobot-*`-style command the docs may name is one this test parses."""
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    names = {argv[0] for _, argv in all_commands()}
    assert names <= set(scripts) | {"lerobot-train", "lerobot-eval"}, names - set(scripts)


@pytest.mark.parametrize(("page", "argv"), all_commands(), ids=lambda x: x if isinstance(x, str) else x[0])
def test_command_lines_parse(page, argv, monkeypatch):
    try:
        parse_command(argv, monkeypatch)
    except SystemExit as e:
        pytest.fail(f"{page}: `{shlex.join(argv)}` does not parse (exit {e.code})")


@pytest.mark.parametrize(
    "argv",
    [["lerobot-train", "--policy.type=latentfb", "--policy.n_skill=20", "--dataset.repo_id=local/x"],
     ["lerobot-eval", "--policy.path=outputs/x", "--env.type=fetch_push", "--eval.n_episode=5"],
     ["latentfb-robustness", "--policy_paths=[a]", "--env.type=fetch_push", "--n_episode=5"],
     ["latentfb-bench", "--benchmarks=fetchpush"],
     ["lerobot-train", "--policy.type=latentfb", "--policy.head=nope", "--dataset.repo_id=local/x"]],
    ids=["train-flag", "eval-flag", "robustness-flag", "bench-flag", "head-value"],
)  # fmt: skip
def test_a_wrong_flag_fails_to_parse(argv, monkeypatch):
    with pytest.raises((SystemExit, Exception)):
        parse_command(argv, monkeypatch)


def test_command_lines_are_extracted():
    text = "```bash\nlerobot-eval --a=1 \\\n  --b=2  # note\npip install x\nlatentfb-push ... [--private=true]\n```\n"
    assert command_lines(text) == [["lerobot-eval", "--a=1", "--b=2"], ["latentfb-push", "--private=true"]]


# --- the Python API -------------------------------------------------------------------------------------------------


def readme_python() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Python API", 1)[1]
    return next(body for lang, body in FENCE.findall(section) if lang == "python")


def test_readme_python_api_runs(monkeypatch):
    monkeypatch.chdir(ROOT)
    start = time.perf_counter()
    scope: dict = {}
    exec(compile(readme_python(), "README.md (Python API)", "exec"), scope)  # noqa: S102
    action, goals, gains, policy = scope["action"], scope["goals"], scope["gains"], scope["policy"]
    assert action.shape == (1, policy.config.action_dim)
    assert goals.shape == (policy.config.n_skills, policy.config.latent_dim)
    assert gains.shape == (policy.config.n_skills, policy.config.action_dim, policy.config.latent_dim)
    assert scope["skills"].skill.shape == (1,)
    assert time.perf_counter() - start < 120
