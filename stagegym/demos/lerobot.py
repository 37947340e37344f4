"""LeRobot export: a demo file (or a task's shipped demos) as a LeRobot dataset folder, written
with pyarrow and the project's mp4 writer; LeRobot itself is not needed
(``pip install 'stagegym[lerobot]'`` brings pyarrow).

Two layouts, LeRobot's ``codebase_version`` (``lerobot.datasets`` reads the one of its
release):

- ``"v3.0"`` (LeRobot 0.4 and later; the default): ``data/chunk-000/file-000.parquet`` holds
  every episode's frames, ``videos/observation.images.<camera>/chunk-000/file-000.mp4`` every
  episode's frames of a camera one after another, ``meta/episodes/chunk-000/file-000.parquet``
  one row per episode (its rows in the data file, its span of each video, its stats),
  ``meta/tasks.parquet``, ``meta/stats.json``, ``meta/info.json``.
- ``"v2.1"`` (LeRobot 0.3): one ``data/chunk-000/episode_000000.parquet`` and one
  ``videos/chunk-000/observation.images.<camera>/episode_000000.mp4`` per episode,
  ``meta/episodes.jsonl``, ``meta/episodes_stats.jsonl``, ``meta/tasks.jsonl``,
  ``meta/stats.json``, ``meta/info.json``.

One frame per step ``t`` of an episode of ``T`` steps (LeRobot keeps no final observation):

==================================  =========================================================
column                              from the demo file
==================================  =========================================================
``observation.state``               ``obs/proprio`` row ``t`` (float32)
``observation.environment_state``   ``obs/state`` row ``t`` (obs modes ``state``, ``rgb+state``)
``observation.<key>``               any other low-dimensional key (``goal``)
``observation.images.<camera>``     ``obs/rgb_<camera>`` row ``t``: a frame of the camera's
                                    mp4 (H.264, yuv420p), at ``timestamp``
``action``                          ``actions[t]``
``next.reward``                     ``rewards[t]`` (the stage reward ``r_t`` by default)
``next.done``                       ``terminations[t] or truncations[t]``; True at ``T - 1``
``next.success``                    the env's ``info["success"]`` after step ``t``
``next.stage``                      ``info["stage"]`` after step ``t``: the stage reward
``next.stage_flags``                ``info["stage_flags"]`` after step ``t``: one bool per stage
                                    (``names``: the stage names, success last)
``timestamp``                       ``t / fps`` (float32)
``frame_index``, ``episode_index``  ``t``; the episode's number (its order in the file)
``index``, ``task_index``           the frame's number over the dataset; 0 (one task)
==================================  =========================================================

``next.success``, ``next.stage`` and ``next.stage_flags`` come from a camera-less replay of
each episode (as in the Minari export). The task (``meta/tasks``) is the first line of the
task's docstring unless ``task=`` says otherwise. Episode metadata also carries the
episode's ``seed``, ``success`` and ``max_stage``. Stats (``min``, ``max``, ``mean``,
``std``, ``count``, quantiles ``q01`` .. ``q99``) are exact: images per channel in
``[0, 1]``, shaped ``(3, 1, 1)`` as LeRobot's are.

Example:
    >>> import json, tempfile, pathlib
    >>> import pyarrow.parquet as pq
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "toy-lerobot"
    >>> _ = export_lerobot("ToyPickPlace", out, obs_mode="state")  # no cameras: no videos
    >>> info = json.loads((out / "meta/info.json").read_text())
    >>> info["codebase_version"], info["fps"], info["total_episodes"] >= 10
    ('v3.0', 10, True)
    >>> frames = pq.read_table(out / "data/chunk-000/file-000.parquet")
    >>> frames.num_rows == info["total_frames"], frames["action"].type.list_size
    (True, 3)
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.atomic import atomic_path, replace, temp_path, write_json, write_text
from stagegym.core import is_image_key
from stagegym.extras import require

__all__ = [
    "DEFAULT_FPS",
    "LEROBOT_VERSIONS",
    "export_lerobot",
    "feature_name",
    "iter_video_frames",
    "task_description",
]

#: the layouts :func:`export_lerobot` writes (LeRobot's ``codebase_version``)
LEROBOT_VERSIONS = ("v3.0", "v2.1")
#: frames per second of the export: StageEnv's ``render_fps``, one frame per agent step
DEFAULT_FPS = 10
#: LeRobot's limit of files per chunk folder (``DEFAULT_CHUNK_SIZE``)
CHUNK_SIZE = 1000
_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
_VIDEO_QUALITY = 8  # imageio's 0-10 scale, as `stagegym demos video`


def feature_name(key: str) -> str:
    """The LeRobot feature of the observation key ``key``.

    Example:
        >>> [feature_name(k) for k in ("proprio", "state", "rgb_top", "goal")]
        ['observation.state', 'observation.environment_state', 'observation.images.top', \
'observation.goal']
    """
    if key == "proprio":
        return "observation.state"
    if key == "state":
        return "observation.environment_state"
    if is_image_key(key):
        return f"observation.images.{key.removeprefix('rgb_')}"
    return f"observation.{key}"


def task_description(env_id: str) -> str:
    """The first line of the task class's docstring (``stagegym info`` shows the rest); the
    class's module imports no simulator.

    Example:
        >>> task_description("StageGym/ToyPickPlace-v0")
        'A point gripper moves a block to a goal disc in the unit square.'
    """
    from stagegym.specs import get_spec

    spec = get_spec(env_id)
    doc = spec.task_class().__doc__ or ""
    first = doc.strip().split("\n\n", 1)[0]
    return " ".join(first.split()) or spec.name


def export_lerobot(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    obs_mode: str | None = None,
    cameras: Sequence[str] | None = None,
    image_size: int | None = None,
    fps: int = DEFAULT_FPS,
    codebase_version: str = "v3.0",
    task: str | None = None,
    robot_type: str | None = None,
    progress: bool = False,
) -> Path:
    """Write the demo file (or task id) ``source`` as a LeRobot dataset in the folder ``out``
    (new, or empty); returns ``out``.

    Observations are rendered as :func:`~stagegym.demos.loading.load` renders them
    (``obs_mode``, ``cameras``, ``image_size``; a compact file at the task's cameras and
    size); ``fps`` sets the timestamps and the videos' frame rate; ``codebase_version`` one of
    :data:`LEROBOT_VERSIONS`. The folder appears whole or not at all (written beside it under
    a temporary name, then renamed).
    """
    require("pyarrow", "lerobot", "stagegym demos export-lerobot")
    from stagegym.demos.interop import _replayed_infos
    from stagegym.demos.loading import load

    if codebase_version not in LEROBOT_VERSIONS:
        raise ValueError(
            f"codebase_version must be one of {LEROBOT_VERSIONS}, got {codebase_version!r}"
        )
    if int(fps) != fps or fps <= 0:
        raise ValueError(f"fps must be a positive whole number, got {fps}")
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out}: exists and is not an empty folder; name a new folder")
    ds = load(source, obs_mode=obs_mode, cameras=cameras, image_size=image_size,
              progress=progress)  # fmt: skip
    with ds:
        if len(ds) == 0:
            raise ValueError(f"{ds.path}: no episodes to export")
        images = sorted(k for k in ds.observation_space.spaces if is_image_key(k))
        for key in images:
            height, width = ds.observation_space[key].shape[:2]
            if height % 2 or width % 2:
                raise ValueError(
                    f"{ds.path}: {key} is {height}x{width}; LeRobot's videos (H.264, yuv420p) "
                    "need even sizes: pass an even image_size"
                )
        infos = _replayed_infos(ds)
        stage_names = list(infos[0]["stage_flags"])  # the env's, success last
        writer = _Writer(
            ds,
            stage_names,
            images,
            fps=int(fps),
            version=codebase_version,
            task=task or task_description(ds.env_id),
            robot_type=robot_type,
        )
        tmp = temp_path(out, directory=True)
        try:
            writer.write(tmp, infos, progress=progress)
            if out.exists():
                out.rmdir()  # empty, checked above
            replace(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return out


class _Writer:
    """The frames, features, stats and files of one export."""

    def __init__(
        self,
        ds: Any,
        stage_names: list[str],
        images: list[str],
        *,
        fps: int,
        version: str,
        task: str,
        robot_type: str | None,
    ) -> None:
        self.ds, self.stage_names, self.images = ds, stage_names, images
        self.fps, self.version, self.task, self.robot_type = fps, version, task, robot_type
        spaces = ds.observation_space.spaces
        self.low_dim = [k for k in spaces if not is_image_key(k)]
        self.lengths = [int(n) for n in ds.lengths]
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(int)

    # ------------------------------------------------------------------ features
    def features(self) -> dict[str, dict[str, Any]]:
        spaces = self.ds.observation_space.spaces
        features: dict[str, dict[str, Any]] = {}
        for key in self.images:
            height, width, channels = spaces[key].shape
            info = {
                "video.height": height,
                "video.width": width,
                "video.codec": "h264",
                "video.pix_fmt": "yuv420p",
                "video.fps": self.fps,
                "video.channels": channels,
                "has_audio": False,
            }
            # v3.0 readers name the depth marker without the prefix (and rename the old one)
            info["is_depth_map" if self.version == "v3.0" else "video.is_depth_map"] = False
            features[feature_name(key)] = {
                "dtype": "video",
                "shape": [height, width, channels],
                "names": ["height", "width", "channels"],
                "info": info,
            }
        for key in self.low_dim:
            features[feature_name(key)] = _vector(spaces[key].shape[0])
        features["action"] = _vector(self.ds.action_space.shape[0])
        features["next.reward"] = _scalar("float32")
        features["next.done"] = _scalar("bool")
        features["next.success"] = _scalar("bool")
        features["next.stage"] = _scalar("int64")
        features["next.stage_flags"] = {
            "dtype": "bool",
            "shape": [len(self.stage_names)],
            "names": list(self.stage_names),
        }
        features["timestamp"] = _scalar("float32")
        for key in ("frame_index", "episode_index", "index", "task_index"):
            features[key] = _scalar("int64")
        return features

    def columns(self, episode: Any, number: int, infos: Mapping[str, Any]) -> dict:
        """The non-video columns of ``episode`` (the ``number``-th), as numpy arrays;
        ``infos``: its replayed ``info`` entries, ``T + 1`` rows each (the reset's first)."""
        steps = episode.num_samples
        done = np.asarray(episode.terminations, bool) | np.asarray(episode.truncations, bool)
        done[-1] = True  # the episode ends here, whether or not the env said so
        columns = {
            feature_name(key): np.asarray(episode.observations[key][:-1], np.float32)
            for key in self.low_dim
        }
        columns.update(
            {
                "action": np.asarray(episode.actions, np.float32),
                "next.reward": np.asarray(episode.rewards, np.float32),
                "next.done": done,
                # the info after each step, as next.* says: rows 1..T
                "next.success": np.asarray(infos["success"][1:], bool),
                "next.stage": np.asarray(infos["stage"][1:], np.int64),
                "next.stage_flags": np.stack(
                    [np.asarray(infos["stage_flags"][n][1:], bool) for n in self.stage_names],
                    axis=1,
                ),
                "timestamp": (np.arange(steps) / self.fps).astype(np.float32),
                "frame_index": np.arange(steps, dtype=np.int64),
                "episode_index": np.full(steps, number, np.int64),
                "index": self.starts[number] + np.arange(steps, dtype=np.int64),
                "task_index": np.zeros(steps, np.int64),
            }
        )
        return columns

    # ------------------------------------------------------------------ writing
    def write(self, root: Path, infos: Sequence[Mapping[str, Any]], *, progress: bool) -> None:
        from tqdm.auto import tqdm

        features = self.features()
        numeric = {k: [] for k, f in features.items() if f["dtype"] != "video"}
        histograms = {feature_name(k): np.zeros((3, 256), np.int64) for k in self.images}
        episode_stats, tables = [], []
        episodes = tqdm(
            enumerate(self.ds), total=len(self.ds), desc="export lerobot", unit="episode",
            disable=not progress,
        )  # fmt: skip
        for number, episode in episodes:
            columns = self.columns(episode, number, infos[number])
            stats = {k: _stats(v) for k, v in columns.items()}
            for key in self.images:
                frames = np.asarray(episode.observations[key][:-1])
                name = feature_name(key)
                counts = _channel_histogram(frames)
                histograms[name] += counts
                stats[name] = _image_stats(counts, len(frames))
                if self.version == "v2.1":
                    _write_video(root / _v21_video_path(name, number), frames, self.fps)
            for k, v in columns.items():
                numeric[k].append(v)
            episode_stats.append(stats)
            table = _table(columns, features)
            if self.version == "v2.1":
                _write_parquet(table, root / _v21_data_path(number))
            else:
                tables.append(table)
        stats = {k: _stats(np.concatenate(v)) for k, v in numeric.items()}
        for name, counts in histograms.items():
            stats[name] = _image_stats(counts, sum(self.lengths))
        write_json(root / "meta/stats.json", _jsonable(stats))
        if self.version == "v2.1":
            self._write_v21_meta(root, features, episode_stats)
        else:
            self._write_v30(root, features, tables, episode_stats)

    def _info(self, features: dict[str, Any]) -> dict[str, Any]:
        episodes = len(self.lengths)
        info: dict[str, Any] = {
            "codebase_version": self.version,
            "robot_type": self.robot_type,
            "total_episodes": episodes,
            "total_frames": int(sum(self.lengths)),
            "total_tasks": 1,
        }
        if self.version == "v2.1":
            info.update(
                total_videos=episodes * len(self.images),
                total_chunks=-(-episodes // CHUNK_SIZE),
                chunks_size=CHUNK_SIZE,
                fps=self.fps,
                splits={"train": f"0:{episodes}"},
                data_path="data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
                video_path="videos/chunk-{episode_chunk:03d}/{video_key}/"
                "episode_{episode_index:06d}.mp4"
                if self.images
                else None,
            )
        else:
            info.update(
                chunks_size=CHUNK_SIZE,
                data_files_size_in_mb=100,
                video_files_size_in_mb=200,
                fps=self.fps,
                splits={"train": f"0:{episodes}"},
                data_path="data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                video_path="videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
                if self.images
                else None,
            )
        info["features"] = features
        return info

    def _episode_extras(self, number: int) -> dict[str, Any]:
        return {
            "seed": int(self.ds.seeds[number]),
            "success": bool(self.ds.successes[number]),
            "max_stage": int(self.ds.max_stages[number]),
        }

    def _write_v21_meta(self, root: Path, features: dict, episode_stats: list[dict]) -> None:
        write_json(root / "meta/info.json", self._info(features))
        write_text(root / "meta/tasks.jsonl", _jsonl([{"task_index": 0, "task": self.task}]))
        rows = [
            {"episode_index": i, "tasks": [self.task], "length": n, **self._episode_extras(i)}
            for i, n in enumerate(self.lengths)
        ]
        write_text(root / "meta/episodes.jsonl", _jsonl(rows))
        stats_rows = [
            {"episode_index": i, "stats": _jsonable(s)} for i, s in enumerate(episode_stats)
        ]
        write_text(root / "meta/episodes_stats.jsonl", _jsonl(stats_rows))

    def _write_v30(
        self, root: Path, features: dict, tables: list[Any], episode_stats: list[dict]
    ) -> None:
        import pyarrow as pa

        _write_parquet(pa.concat_tables(tables), root / "data/chunk-000/file-000.parquet")
        videos = [feature_name(key) for key in self.images]
        for key, name in zip(self.images, videos, strict=True):
            # one camera's frames of every episode, streamed: a whole dataset's images need
            # not fit in memory
            frames = (frame for episode in self.ds for frame in episode.observations[key][:-1])
            _write_video(root / f"videos/{name}/chunk-000/file-000.mp4", frames, self.fps)
        rows: list[dict[str, Any]] = []
        for i, n in enumerate(self.lengths):
            start = int(self.starts[i])
            row: dict[str, Any] = {
                "episode_index": i,
                "tasks": [self.task],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": start,
                "dataset_to_index": start + n,
            }
            for name in videos:
                row[f"videos/{name}/chunk_index"] = 0
                row[f"videos/{name}/file_index"] = 0
                row[f"videos/{name}/from_timestamp"] = start / self.fps
                row[f"videos/{name}/to_timestamp"] = (start + n) / self.fps
            row["meta/episodes/chunk_index"] = 0
            row["meta/episodes/file_index"] = 0
            for feature, stats in episode_stats[i].items():
                for stat, value in stats.items():
                    row[f"stats/{feature}/{stat}"] = np.asarray(value).tolist()
            row.update(self._episode_extras(i))
            rows.append(row)
        table = pa.Table.from_pylist(rows)
        _write_parquet(table, root / "meta/episodes/chunk-000/file-000.parquet")
        _write_parquet(_tasks_table([self.task]), root / "meta/tasks.parquet")
        write_json(root / "meta/info.json", self._info(features))


# ----------------------------------------------------------------------------- helpers
def _vector(size: int) -> dict[str, Any]:
    return {"dtype": "float32", "shape": [int(size)], "names": None}


def _scalar(dtype: str) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [1], "names": None}


def _v21_data_path(number: int) -> str:
    return f"data/chunk-{number // CHUNK_SIZE:03d}/episode_{number:06d}.parquet"


def _v21_video_path(name: str, number: int) -> str:
    return f"videos/chunk-{number // CHUNK_SIZE:03d}/{name}/episode_{number:06d}.mp4"


def _table(columns: Mapping[str, np.ndarray], features: Mapping[str, Any]) -> Any:
    """The pyarrow table of ``columns``: scalars as plain columns, vectors as fixed-size
    lists (what ``datasets.Sequence(length=n)`` is in arrow), in the order of ``features``."""
    import pyarrow as pa

    arrays, names = [], []
    for name in features:
        if name not in columns:
            continue  # a video
        values = np.ascontiguousarray(columns[name])
        if values.ndim == 1:
            arrays.append(pa.array(values))
        else:
            flat = pa.array(values.reshape(-1))
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, values.shape[1]))
        names.append(name)
    return pa.Table.from_arrays(arrays, names=names)


def _tasks_table(tasks: Sequence[str]) -> Any:
    """``meta/tasks.parquet``: ``task_index`` indexed by the task text, with the pandas
    metadata that makes ``pandas.read_parquet`` give that index back (LeRobot reads it so)."""
    import pyarrow as pa

    table = pa.table(
        {"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(list(tasks))}
    )
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    return table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)})


def _write_parquet(table: Any, path: Path) -> None:
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def _write_video(path: Path, frames: Iterable[np.ndarray], fps: int) -> None:
    from stagegym.video import write_mp4

    write_mp4(path, frames, fps=fps, quality=_VIDEO_QUALITY)


def _stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's per-feature stats over the rows of ``values``: each of shape ``(D,)`` (``(1,)``
    for a scalar column), ``count`` the number of rows."""
    x = np.asarray(values, np.float64)
    x = x.reshape(len(x), -1)
    stats = {
        "min": x.min(axis=0),
        "max": x.max(axis=0),
        "mean": x.mean(axis=0),
        "std": x.std(axis=0),
        "count": np.array([len(x)]),
    }
    for q, value in zip(_QUANTILES, np.quantile(x, _QUANTILES, axis=0), strict=True):
        stats[f"q{round(q * 100):02d}"] = value
    return stats


def _channel_histogram(frames: np.ndarray) -> np.ndarray:
    """Per channel, how many pixels of ``frames`` (N, H, W, 3 uint8) have each value."""
    pixels = frames.reshape(-1, frames.shape[-1])
    return np.stack([np.bincount(pixels[:, c], minlength=256) for c in range(pixels.shape[1])])


def _image_stats(counts: np.ndarray, frames: int) -> dict[str, np.ndarray]:
    """Exact per-channel stats of pixels in ``[0, 1]`` from their value counts (3, 256),
    shaped ``(3, 1, 1)`` as LeRobot's image stats; ``count`` is the number of frames."""
    values = np.arange(256) / 255.0
    total = counts.sum(axis=1)
    mean = (counts * values).sum(axis=1) / total
    var = (counts * (values - mean[:, None]) ** 2).sum(axis=1) / total
    present = counts > 0
    stats = {
        "min": np.array([values[p].min() for p in present]),
        "max": np.array([values[p].max() for p in present]),
        "mean": mean,
        "std": np.sqrt(var),
    }
    cumulative = np.cumsum(counts, axis=1)
    for q in _QUANTILES:
        index = [int(np.searchsorted(c, q * t)) for c, t in zip(cumulative, total, strict=True)]
        stats[f"q{round(q * 100):02d}"] = values[index]
    stats = {k: v.reshape(3, 1, 1) for k, v in stats.items()}
    stats["count"] = np.array([frames])
    return stats


def _jsonable(stats: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, Any]:
    return {f: {k: np.asarray(v).tolist() for k, v in s.items()} for f, s in stats.items()}


def _jsonl(rows: Sequence[Mapping[str, Any]]) -> str:
    return "".join(json.dumps(row) + "\n" for row in rows)


def iter_video_frames(path: str | os.PathLike[str]) -> Iterator[np.ndarray]:
    """The frames of the mp4 at ``path`` (uint8 HxWx3), decoded by imageio-ffmpeg."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    for frame in reader:
        yield np.frombuffer(frame, np.uint8).reshape(height, width, 3)
