"""A cached robustness sweep is reused only for the checkpoints it evaluated (`jobs.cached_sweep`): the cache is found
by file name, and a name can outlive what it named (a retrained model, an execution variant of the same weights)."""

import json
from pathlib import Path

from lerobot_latentfb.benchmarks.jobs import DIGEST_SUFFIX, cached_sweep, checkpoint_digest, robustness, variant


def checkpoint(folder: Path, weights: bytes, sample_latent: bool = False) -> Path:
    """A checkpoint folder's files as the trainers write them (their bytes are all the digest reads)."""
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"type": "latentfb", "sample_latent": sample_latent}))
    (folder / "model.safetensors").write_bytes(weights)
    (folder / "policy_preprocessor_step_3_normalizer_processor.safetensors").write_bytes(b"stats")
    (folder / "train_config.json").write_text(json.dumps({"output_dir": str(folder)}))  # where it ran: not executed
    return folder


def test_a_sweep_is_reused_for_its_own_checkpoint_only(tmp_path):
    model = checkpoint(tmp_path / "a" / "pretrained_model", b"weights")
    out = tmp_path / "eval" / "latentfb_s0.json"
    out.parent.mkdir()
    out.write_text(json.dumps({"policies": {"latentfb_s0": {"auc": 0.5}}}))
    assert cached_sweep(out, [model]) is None  # written before the digest existed: evaluated again
    out.with_suffix(DIGEST_SUFFIX).write_text(checkpoint_digest([model]))
    assert cached_sweep(out, [model]) == {"policies": {"latentfb_s0": {"auc": 0.5}}}
    # reused without evaluating: env=None would fail at the first step of an evaluation
    assert robustness([model], ["latentfb_s0"], None, (0.0,), 0, 1, tmp_path, out)["policies"]["latentfb_s0"]
    copy = checkpoint(tmp_path / "copy" / "pretrained_model", b"weights")  # same files, another run's paths
    assert checkpoint_digest([copy]) == checkpoint_digest([model])

    retrained = checkpoint(tmp_path / "b" / "pretrained_model", b"other weights")
    assert cached_sweep(out, [retrained]) is None
    sampled = variant(model, (("sample_latent", True),), tmp_path / "variants" / "pretrained_model")
    assert (sampled / "model.safetensors").is_symlink()  # the same weights, another execution
    assert cached_sweep(out, [sampled]) is None
    assert checkpoint_digest([model, retrained]) != checkpoint_digest([retrained, model])  # a sweep's order counts
    assert checkpoint_digest([]) != checkpoint_digest([model])  # the scripted expert's sweep is no model's
