"""The UCI Character Trajectories data (the paper's robot writing task, §IV-E) as a LeRobotDataset.

No package ships the data offline, so the user supplies `mixoutALL_shifted.mat` (UCI ML repository,
"Character Trajectories"). Its structure, as scipy.io.loadmat returns it:
  - `mixout`: a 1×2858 cell; sample i is a 3×T_i array of pen-tip x, y and pen-force velocities
    (numerically differentiated, Gaussian-smoothed, 200 Hz);
  - `consts`: a struct with `charlabels` (1×2858, 1-based indices into `key`) and `key` (the 20
    letters, a cell of one-character strings).
Velocities are integrated to positions starting at (0, 0, 0): state x_t = Σ_{k<t} v_k, action
u_t = x_{t+1} − x_t (= v_t at full rate); z is the integrated force channel (pen pressure relative to
the start, higher = pressing harder). Task = the letter; `observation.environment_state` = its one-hot
over the 20 letters (the paper's character token, written by `letters.write_letter_episodes`).
"""

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import scipy.io
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tqdm import tqdm

from lerobot_latentfb.datasets.letters import write_letter_episodes
from lerobot_latentfb.errors import LatentFBError

SAMPLE_RATE = 200  # Hz, of the tablet recordings
FIX = "pass the UCI file mixoutALL_shifted.mat (variables mixout and consts.charlabels / consts.key)"


def structure_error(key: str, expected: str, found: str) -> LatentFBError:
    return LatentFBError(f"mixoutALL_shifted.mat: {key}", expected, found, FIX)


def cell_items(value: object, key: str) -> list:
    """The elements of a MATLAB cell array (a numpy object array of any shape) in order."""
    if not isinstance(value, np.ndarray) or value.dtype != object:
        found = f"an array of dtype {value.dtype}" if isinstance(value, np.ndarray) else type(value).__name__
        raise structure_error(key, "a cell array", found)
    return list(value.ravel())


def struct_field(struct: object, name: str) -> np.ndarray:
    """Field `name` of a 1×1 MATLAB struct as loadmat returns it (a structured numpy array)."""
    names = getattr(getattr(struct, "dtype", None), "names", None) or ()
    if name not in names:
        raise structure_error(f"consts.{name}", f"a struct with field {name!r}", f"fields {list(names)}")
    return np.asarray(struct[name].ravel()[0])


def parse_key(key: np.ndarray) -> list[str]:
    """`consts.key` as a list of letters: a cell of one-character strings (or one char array)."""
    if key.dtype == object:
        return [str(np.asarray(k).ravel()[0]) if np.asarray(k).size else "" for k in key.ravel()]
    if key.dtype.kind == "U":
        return list("".join(key.ravel()))
    raise structure_error("consts.key", "a cell of letters", f"an array of dtype {key.dtype}")


def read_character_trajectories(path: str | Path) -> list[tuple[np.ndarray, str]]:
    """[(velocities (3, T), letter)] for every sample of the file, in file order."""
    path = Path(path)
    if not path.is_file():
        raise LatentFBError("mat_path", "an existing .mat file", f"no file {path}", FIX)
    try:
        mat = scipy.io.loadmat(path)
    except (scipy.io.matlab.MatReadError, ValueError, TypeError, OSError, NotImplementedError) as err:
        # NotImplementedError: a v7.3 (HDF5) file, which loadmat cannot read; re-save it with -v7
        raise LatentFBError("mat_path", "a MATLAB .mat file", f"{path}: {err}", FIX) from None
    for name in ("mixout", "consts"):
        if name not in mat:
            found = sorted(k for k in mat if not k.startswith("__"))
            raise structure_error(name, f"a variable {name!r}", f"variables {found}")
    samples = cell_items(mat["mixout"], "mixout")
    labels = struct_field(mat["consts"], "charlabels").ravel()
    key = parse_key(struct_field(mat["consts"], "key"))
    if len(labels) != len(samples):
        raise structure_error("consts.charlabels", f"one label per sample ({len(samples)})", f"{len(labels)}")
    if not np.issubdtype(labels.dtype, np.number) or labels.min() < 1 or labels.max() > len(key):
        raise structure_error(
            "consts.charlabels", f"1-based indices into consts.key (1..{len(key)})", f"values {labels[:5]}..."
        )
    result = []
    for i, (sample, label) in enumerate(zip(samples, labels, strict=True)):
        v = np.asarray(sample)
        if v.ndim != 2 or v.shape[0] != 3 or v.shape[1] < 2 or not np.isfinite(v).all():
            raise structure_error(f"mixout{{{i + 1}}}", "a finite 3×T array with T ≥ 2", f"shape {v.shape}")
        result.append((v.astype(np.float64), key[int(label) - 1]))
    return result


def integrate(velocities: np.ndarray, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """States (T', 3) and actions (T', 3) from velocities (3, T): x_0 = 0, x_{t+1} = x_t + v_t, keeping
    every `stride`-th position (T' = ⌈T / stride⌉, each action the displacement over `stride` steps)."""
    full = np.concatenate([np.zeros((1, 3)), np.cumsum(velocities.T, axis=0)])  # (T + 1, 3)
    keep = np.unique(np.r_[np.arange(0, len(full), stride), len(full) - 1])  # always the final position
    positions = full[keep]
    return positions[:-1], np.diff(positions, axis=0)


def episodes(
    path: str | Path,
    letters: Sequence[str] | None = None,
    stride: int = 1,
    max_per_letter: int | None = None,
) -> Iterator[tuple[np.ndarray, np.ndarray, str]]:
    """(states, actions, letter) for `letters.write_letter_episodes`, optionally only `letters` and
    at most `max_per_letter` samples of each (in file order)."""
    if stride < 1:
        raise LatentFBError("stride", "an integer ≥ 1", repr(stride), "pass 1 (200 Hz) or e.g. 4 (50 Hz)")
    samples = read_character_trajectories(path)
    known = sorted({c for _, c in samples})
    if letters is not None and (not letters or set(letters) - set(known)):
        raise LatentFBError(
            "letters", f"letters from the file: {''.join(known)}", repr(list(letters)), "pick from those"
        )
    taken: dict[str, int] = {}
    for velocities, letter in samples:
        if letters is not None and letter not in letters:
            continue
        if max_per_letter is not None and taken.get(letter, 0) >= max_per_letter:
            continue
        taken[letter] = taken.get(letter, 0) + 1
        yield (*integrate(velocities, stride), letter)


def write_character_dataset(
    mat_path: str | Path,
    root: str | Path,
    repo_id: str = "local/character_trajectories",
    letters: Sequence[str] | None = None,
    stride: int = 1,
    max_per_letter: int | None = None,
    progress: bool = True,
) -> LeRobotDataset:
    """A LeRobotDataset at `root` (which must not exist yet) at fps = round(200 / stride)."""
    fps = max(1, round(SAMPLE_RATE / stride))
    stream = episodes(mat_path, letters, stride, max_per_letter)
    return write_letter_episodes(root, repo_id, fps, tqdm(stream, "writing characters", disable=not progress))
