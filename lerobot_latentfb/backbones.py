"""Backbones: observation → features h. State vectors, camera images and the task string.

The state path is the paper's: an MLP trunk on the concatenated low-dim inputs (an LSTM over frames for a
history). Cameras and tasks add features that are concatenated with the state before the trunk, so the
head sees one vector h either way, and a state-only policy runs exactly the ops it ran before they existed.
"""

from pathlib import Path

import torch
import torchvision
from torch import Tensor, nn

from lerobot_latentfb.errors import LatentFBError

# torchvision's ImageNet statistics: what its ResNet weights expect. LeRobot's ACT / Diffusion normalise images
# with these too when they load ImageNet weights; here they are fixed buffers, so images need no dataset stats.
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def mlp(in_dim: int, hidden_dims: tuple[int, ...] | list[int], out_dim: int | None = None) -> nn.Sequential:
    """Linear-ReLU stack; a final linear layer to `out_dim` when given (no activation after it)."""
    layers: list[nn.Module] = []
    for width in hidden_dims:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    if out_dim is not None:
        layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class StateBackbone(nn.Module):
    """Concatenates the normalised low-dim inputs into o and runs an MLP trunk: o → h.

    With `n_obs_steps` > 1 the input is a history (B, T, D): the trunk encodes every frame and an LSTM
    over the frames gives h (the paper's writing-task encoder: MLP + LSTM). `current_observation` — the
    normalised `observation.state` ⊕ `observation.environment_state` of the last frame — is what the
    latentfb decoder reconstructs.
    """

    def __init__(self, state_keys: list[str], in_dim: int, hidden_dims: tuple[int, ...], n_obs_steps: int = 1):
        super().__init__()
        self.state_keys = list(state_keys)
        self.trunk = mlp(in_dim, hidden_dims)
        self.feature_dim = hidden_dims[-1]
        self.history = nn.LSTM(self.feature_dim, self.feature_dim, batch_first=True) if n_obs_steps > 1 else None

    def observation_vector(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, D), or (B, T, D) for a history; (B, 0) for a policy without state inputs."""
        if len(self.state_keys) == 1:
            return batch[self.state_keys[0]]
        if not self.state_keys:
            first = next(v for v in batch.values() if isinstance(v, Tensor))
            return first.new_zeros(first.shape[0], 0)
        return torch.cat([batch[k] for k in self.state_keys], dim=-1)

    @staticmethod
    def current_observation(obs: Tensor) -> Tensor:
        return obs[:, -1] if obs.ndim == 3 else obs

    def forward(self, obs: Tensor) -> Tensor:
        h = self.trunk(obs)
        if self.history is not None:
            h = self.history(h)[0][:, -1]  # the LSTM output at the current frame
        return h


def small_cnn(out_channels: int = 64) -> nn.Sequential:
    """4 strided 3×3 convolutions (÷16 resolution): a CPU-sized stand-in for a ResNet (~0.1 M parameters)."""
    widths = (16, 32, 64, out_channels)
    layers: list[nn.Module] = []
    in_channels = 3
    for width in widths:
        layers += [nn.Conv2d(in_channels, width, 3, stride=2, padding=1), nn.ReLU()]
        in_channels = width
    return nn.Sequential(*layers)


def load_local_weights(module: nn.Module, path: str) -> None:
    """A torchvision state dict from a local file; nothing is ever downloaded."""
    if not Path(path).is_file():
        raise LatentFBError(
            "policy.pretrained_backbone_weights", "a local file holding a torchvision state dict",
            repr(path),
            "save one where the hub is reachable (torch.save(torchvision.models.resnet18(weights='DEFAULT')"
            ".state_dict(), 'resnet18.pt')) and pass its path; or leave it None for random init",
        )  # fmt: skip
    state = torch.load(path, map_location="cpu", weights_only=True)
    missing, unexpected = module.load_state_dict(state, strict=False)
    if [k for k in missing if not k.startswith("fc.")]:
        raise LatentFBError("policy.pretrained_backbone_weights", "the weights of the configured vision_backbone",
                            f"missing {missing[:5]}, unexpected {unexpected[:5]}",
                            "pass weights saved from the same torchvision model")  # fmt: skip


class ImageEncoder(nn.Module):
    """One encoder shared by every camera: (B, 3, H, W) in [0, 1] → (B, image_feature_dim) per camera.

    A torchvision ResNet without its classifier (the backbone LeRobot's ACT and Diffusion use), or
    `small_cnn`; global average pooling, then a linear projection to `feature_dim` features per camera.
    """

    def __init__(self, image_keys: list[str], backbone: str, feature_dim: int, weights: str | None = None,
                 crop_shape: tuple[int, int] | None = None, crop_is_random: bool = True):  # fmt: skip
        super().__init__()
        self.image_keys = list(image_keys)
        self.crop_shape, self.crop_is_random = crop_shape, crop_is_random
        if backbone == "small_cnn":
            self.net, width = small_cnn(), 64
        else:
            resnet = getattr(torchvision.models, backbone)(weights=None)  # random init: no download, ever
            if weights is not None:
                load_local_weights(resnet, weights)
            width = resnet.fc.in_features
            self.net = nn.Sequential(*list(resnet.children())[:-2])  # drop avgpool + fc: keep the feature map
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.project = nn.Linear(width, feature_dim)
        self.feature_dim = feature_dim * len(self.image_keys)

    def forward(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, n_cameras · feature_dim): the cameras in `image_keys` order, stacked through one forward."""
        images = torch.cat([batch[k] for k in self.image_keys], dim=0)  # (n_cam · B, 3, H, W)
        if self.crop_shape is not None:
            images = crop(images, self.crop_shape, random=self.training and self.crop_is_random)
        pooled = self.net((images - self.mean) / self.std).mean(dim=(-2, -1))
        features = self.project(pooled)
        return torch.cat(features.chunk(len(self.image_keys), dim=0), dim=-1)


def crop(images: Tensor, shape: tuple[int, int], random: bool) -> Tensor:
    """(N, C, H, W) → (N, C, h, w): a random window per image (training augmentation, as LeRobot's Diffusion
    `crop_is_random`), else the centre window. Per image, not one window for the batch as torchvision's
    RandomCrop on a batch tensor gives: every frame in a batch sees its own shift."""
    (n, _, height, width), (h, w) = images.shape, shape
    if not random:
        top, left = (height - h) // 2, (width - w) // 2
        return images[:, :, top : top + h, left : left + w]
    top = torch.randint(0, height - h + 1, (n, 1, 1), device=images.device)
    left = torch.randint(0, width - w + 1, (n, 1, 1), device=images.device)
    rows = top + torch.arange(h, device=images.device).view(1, h, 1)  # (N, h, 1)
    cols = left + torch.arange(w, device=images.device).view(1, 1, w)  # (N, 1, w)
    picked = images.permute(0, 2, 3, 1)[torch.arange(n, device=images.device).view(n, 1, 1), rows, cols]
    return picked.permute(0, 3, 1, 2)  # (N, h, w, C) → (N, C, h, w)


class FrozenTextEncoder:
    """Task strings → sentence embeddings from a LOCAL transformers text model (`policy.text_encoder_path`).

    E.g. sentence-transformers/all-MiniLM-L6-v2 saved with `save_pretrained` where the hub is reachable. The
    last hidden states are mean-pooled over the tokens and L2-normalised (what that model's sentence embedding
    is), frozen and cached per string. Not an nn.Module: its weights are neither trained nor saved in the policy's
    checkpoint, which names the folder instead. Nothing is ever downloaded (`local_files_only`).
    """

    def __init__(self, path: str | None):
        if path is None or not (Path(path) / "config.json").is_file():
            raise LatentFBError(
                "policy.text_encoder_path", "a local folder holding a transformers text model (its config.json, "
                "weights and tokenizer)", repr(path),
                "save one where the hub is reachable (AutoModel / AutoTokenizer .from_pretrained(name)"
                ".save_pretrained(folder)) and pass --policy.text_encoder_path=<folder>, or use "
                "--policy.task_encoder=table",
            )  # fmt: skip
        try:
            import transformers
        except ImportError:
            raise LatentFBError("policy.task_encoder", "the transformers package for task_encoder=text",
                                "it is not installed", "pip install 'lerobot-latentfb[text]'") from None  # fmt: skip
        transformers.logging.set_verbosity_error()  # its load messages and bars are noise in train / eval output
        transformers.logging.disable_progress_bar()
        self.tokenizer = transformers.AutoTokenizer.from_pretrained(path, local_files_only=True)
        self.model = transformers.AutoModel.from_pretrained(path, local_files_only=True).eval()
        self.dim: int = self.model.config.hidden_size
        self.cache: dict[str, Tensor] = {}

    @torch.no_grad()
    def __call__(self, texts: list[str]) -> Tensor:
        """(len(texts), dim) on the CPU; each new string is encoded once."""
        new = [t for t in dict.fromkeys(texts) if t not in self.cache]
        if new:
            tokens = self.tokenizer(new, padding=True, truncation=True, return_tensors="pt")
            hidden = self.model(**tokens).last_hidden_state
            mask = tokens["attention_mask"].unsqueeze(-1).to(hidden.dtype)
            pooled = (hidden * mask).sum(dim=1) / mask.sum(dim=1).clamp_min(1)
            self.cache.update(zip(new, torch.nn.functional.normalize(pooled, dim=-1), strict=True))
        return torch.stack([self.cache[t] for t in texts])
