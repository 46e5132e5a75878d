"""omniloc: where is the robot, from one omnidirectional image.

The Python face of the omniloc library (the same code as the ``omniloc`` command line, called in
process; the GIL is released while it works)::

    import omniloc
    m = omniloc.Map.build(["train-cloudy.mcap"])          # the measured best defaults
    est = m.localize(log="test-night.mcap")               # numpy structured array
    print(omniloc.report(est)["hit_ratio"])

What you choose:

* the map's parameters (``Map.build``): the descriptor, the zones, the rough classifier, the fine
  step; the defaults are the configuration the README measures best (HOG, room zones, LDA,
  retrieval, one image per 0.3 m);
* the localization method (``map.localize``): ``hierarchical`` (the map's classifier, then its
  fine step), ``global-nn``, ``nearest-representative`` or ``visual-compass``;
* with odometry, tracking (``map.track``): ``causal`` (online) or ``smoothed`` (the whole log).
"""

from __future__ import annotations

import datetime
import json
import os
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional, Sequence, Union

import numpy as np

from . import _native
from ._native import DescriptorError, InputError, LogError, MapError, OmnilocError

__all__ = [
    "Calibration",
    "DescriptorError",
    "ESTIMATE_DTYPE",
    "FRAME_DTYPE",
    "InputError",
    "LogData",
    "LogError",
    "Map",
    "MapError",
    "OmnilocError",
    "describe",
    "descriptor_config",
    "estimates_from_json",
    "estimates_to_json",
    "read_log",
    "read_estimates",
    "report",
    "__version__",
]

__version__ = _native.version()

PathLike = Union[str, "os.PathLike[str]"]

#: One row per frame of an image log (`read_log`).
FRAME_DTYPE = np.dtype(
    [
        ("name", object),
        ("time_ns", np.uint64),
        ("x", np.float64),
        ("y", np.float64),
        ("heading", np.float64),
        ("room", object),
        ("truth", np.bool_),
    ]
)

#: One row per estimate (`Map.localize`, `Map.track`, `read_estimates`): the fields of the
#: omniloc.Estimate message (schemas/omniloc.Estimate.json). Absent values are NaN (numbers) or
#: "" (names); times per step are in microseconds.
ESTIMATE_DTYPE = np.dtype(
    [
        ("time_ns", np.uint64),
        ("image_name", object),
        ("source_log", object),
        ("method", object),
        ("track", object),
        ("x", np.float64),
        ("y", np.float64),
        ("heading", np.float64),
        ("zone", object),
        ("confidence", np.float64),
        ("margin", np.float64),
        ("rejected", np.bool_),
        ("map_image", object),
        ("landed_room", object),
        ("truth_x", np.float64),
        ("truth_y", np.float64),
        ("truth_heading", np.float64),
        ("room", object),
        ("true_zone", object),
        ("error_cm", np.float64),
        ("heading_error_deg", np.float64),
        ("us_decode", np.float64),
        ("us_unwarp", np.float64),
        ("us_descriptor", np.float64),
        ("us_rough", np.float64),
        ("us_fine", np.float64),
        ("us_total", np.float64),
    ]
)

_STEPS = ("decode", "unwarp", "descriptor", "rough", "fine", "total")


def _num(v: Optional[float]) -> float:
    return float("nan") if v is None else v


def _opt(v: float) -> Optional[float]:
    return None if v != v else float(v)


def estimates_from_json(text: str) -> np.ndarray:
    """A structured array (`ESTIMATE_DTYPE`) of a JSON list of omniloc.Estimate messages."""
    items = json.loads(text)
    out = np.empty(len(items), dtype=ESTIMATE_DTYPE)
    for i, e in enumerate(items):
        t = e.get("truth") or {}
        micros = e["micros"]
        out[i] = (
            e["timestamp"]["sec"] * 1_000_000_000 + e["timestamp"]["nsec"],
            e["image_name"],
            e["source_log"],
            e["method"],
            e.get("track") or "",
            e["x"],
            e["y"],
            _num(e.get("heading")),
            e["zone"],
            e["confidence"],
            _num(e.get("margin")),
            e["rejected"],
            e["map_image"],
            e["landed_room"],
            _num(t.get("x")),
            _num(t.get("y")),
            _num(t.get("heading")),
            e.get("room") or "",
            e.get("true_zone") or "",
            _num(e.get("error_cm")),
            _num(e.get("heading_error_deg")),
            *(micros[s] for s in _STEPS),
        )
    return out


def estimates_to_json(estimates: np.ndarray) -> str:
    """The JSON list of omniloc.Estimate messages of a structured array (`ESTIMATE_DTYPE`)."""
    items = []
    for r in np.asarray(estimates):
        ns = int(r["time_ns"])
        truth = None
        if r["truth_x"] == r["truth_x"]:
            truth = {"x": float(r["truth_x"]), "y": float(r["truth_y"]), "heading": float(r["truth_heading"])}
        e = {
            "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
            "image_name": r["image_name"],
            "source_log": r["source_log"],
            "method": r["method"],
            "x": float(r["x"]),
            "y": float(r["y"]),
            "heading": _opt(r["heading"]),
            "zone": r["zone"],
            "confidence": float(r["confidence"]),
            "margin": _opt(r["margin"]),
            "rejected": bool(r["rejected"]),
            "map_image": r["map_image"],
            "landed_room": r["landed_room"],
            "truth": truth,
            "room": r["room"] or None,
            "true_zone": r["true_zone"] or None,
            "error_cm": _opt(r["error_cm"]),
            "heading_error_deg": _opt(r["heading_error_deg"]),
            "micros": {s: float(r["us_" + s]) for s in _STEPS},
        }
        if r["track"]:
            e["track"] = r["track"]
        items.append(e)
    return json.dumps(items)


@dataclass(frozen=True)
class Calibration:
    """Where the mirror's ring lies in the omnidirectional image (or that the camera is a 360
    camera's equirectangular frame). Read it from a log (`Calibration.of_log`) or a map
    (`Map.calibration`); its fields are those of the log's calibration record."""

    fields: Dict[str, Any]

    @staticmethod
    def of_log(path: PathLike) -> "Calibration":
        return Calibration(json.loads(_native.calibration_of_log(os.fspath(path))))

    def to_json(self) -> str:
        return json.dumps(self.fields)


@dataclass
class LogData:
    """An image log read whole: `frames` (`FRAME_DTYPE`), `images` (N, H, W, 3) uint8 RGB,
    `calibration` and the log's facts (`info`)."""

    path: str
    frames: np.ndarray
    images: np.ndarray
    calibration: Calibration
    info: Dict[str, Any]

    def __len__(self) -> int:
        return len(self.frames)


def read_log(path: PathLike) -> LogData:
    """Reads an image log (from ``omniloc ingest`` or ``omniloc simulate``): every frame's image
    decoded, with its name, time, ground-truth pose (``truth`` False where the recording had no
    pose at its time), and room. Raises `LogError` for a missing or damaged log."""
    raw = _native.read_log(os.fspath(path))
    n = len(raw["name"])
    frames = np.empty(n, dtype=FRAME_DTYPE)
    for key in ("name", "room"):
        frames[key] = raw[key]
    for key in ("time_ns", "x", "y", "heading", "truth"):
        frames[key] = raw[key]
    info = json.loads(raw["info"])
    return LogData(os.fspath(path), frames, raw["images"], Calibration(info["calibration"]), info)


def descriptor_config(descriptor: str = "hog", **params: Any) -> Dict[str, Any]:
    """The full configuration of a descriptor: ``hog`` (the default), ``gist`` or ``cnn`` (an
    ONNX network's layer: ``model=PATH``, ``layer=NAME``), with its defaults and then `params`
    (the descriptor's own, e.g. ``cells=8``, and the panorama's ``rows``/``columns``)."""
    return json.loads(_native.descriptor_config(descriptor, json.dumps(params)))


def _config_json(descriptor: Union[str, Dict[str, Any]]) -> str:
    if isinstance(descriptor, dict):
        return json.dumps(descriptor)
    return _native.descriptor_config(descriptor, "{}")


def _images(images: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(images, dtype=np.uint8)
    if a.ndim == 3:
        a = a[None]
    if a.ndim != 4 or a.shape[-1] != 3:
        raise InputError(f"images of shape {np.shape(images)}: (N, H, W, 3) or (H, W, 3) RGB uint8 expected")
    return a


def _calibration_json(calibration: Union[Calibration, Dict[str, Any], None], fallback: Optional[str]) -> str:
    if isinstance(calibration, Calibration):
        return calibration.to_json()
    if isinstance(calibration, dict):
        return json.dumps(calibration)
    if fallback is None:
        raise InputError("calibration: give the camera's calibration (Calibration.of_log(path), or a log's LogData.calibration)")
    return fallback


def describe(
    images: np.ndarray,
    calibration: Union[Calibration, Dict[str, Any]],
    descriptor: Union[str, Dict[str, Any]] = "hog",
) -> np.ndarray:
    """Global descriptors of omnidirectional images: RGB uint8 (N, H, W, 3) (or one (H, W, 3))
    in, float32 (N, D) out, each row of unit length. Choose the camera's `calibration` (where the
    mirror's ring lies; `Calibration.of_log`) and the `descriptor` (a name with defaults, or a
    configuration from `descriptor_config` or a map's). Equal, value for value, to what
    ``omniloc describe`` writes for the same images."""
    return _native.describe(_images(images), _calibration_json(calibration, None), _config_json(descriptor))


class Map:
    """A two-layer map: zones (rooms or clusters), a rough classifier from descriptor to zone,
    and a fine step inside the zone. Build one (`Map.build`), or load an ``.omap`` file written
    by ``omniloc map build`` or `Map.save`."""

    def __init__(self, native: "_native.NativeMap") -> None:
        self._native = native

    @staticmethod
    def build(logs: Sequence[PathLike], **params: Any) -> "Map":
        """Builds a map from training logs (image logs, or descriptor logs of one configuration).

        The parameters you may choose (all have the measured best defaults):

        * ``descriptor``: ``"hog"`` (default), ``"gist"``, ``"cnn"``, or a configuration from
          `descriptor_config`;
        * ``zones``: ``"rooms"`` (default), ``"spectral:N"``, ``"spectral:auto"``;
        * ``rough``: ``"lda"`` (default), ``"svm"``, ``"rf"``, ``"nb"``, ``"mlp"``, ``"nearest"``;
        * ``fine``: ``"retrieval"`` (default) or ``"regression"``;
        * ``augment`` (e.g. ``"rotation,blur:16"``), ``augment_classifier``;
        * ``thin`` (metres of path between kept training images, 0.3), ``seed`` (1),
          ``keep_panoramas`` (True: the visual compass needs them).

        The same logs and parameters give the same map, byte for byte, as ``omniloc map build``.
        """
        doc: Dict[str, Any] = {}
        for key, value in params.items():
            if key == "descriptor":
                doc["descriptor"] = json.loads(_config_json(value))
            elif key == "thin":
                doc["thin_metres"] = float(value)
            else:
                doc[key] = value
        return Map(_native.NativeMap.build([os.fspath(p) for p in logs], json.dumps(doc)))

    @staticmethod
    def load(path: PathLike, search: Optional[str] = None) -> "Map":
        """Loads an ``.omap`` file (its checksum is verified). Raises `MapError`.

        ``search`` is how zones and maps of 2,048 images or more are searched: ``"indexed"``
        (an inverted file, near-constant time per query) or ``"exact"`` (every image compared;
        3 to 6x the indexed time at 50,000 images, 10 to 19x at 500,000) or ``"graph"`` (a
        graph, HNSW, built at the first search: the fastest where the map's places differ, not
        exact among near twins of one place), as ``omniloc localize --search``. Smaller sets are searched exactly either way. Raises `InputError` for
        another value. None (the default): ``"graph"`` for a map that keeps its graphs
        (``omniloc map build --search graph``), else ``"indexed"``. A map is saved for the
        search it was loaded for: under ``"graph"`` its file keeps the graphs."""
        return Map(_native.NativeMap.load(os.fspath(path), search))

    def save(self, path: PathLike) -> None:
        """Writes the map (to a temporary file renamed into place)."""
        self._native.save(os.fspath(path))

    def update(
        self,
        add: Sequence[PathLike] = (),
        remove: Sequence[str] = (),
        retune: bool = False,
        allow_other_camera: bool = False,
        date: Optional[str] = None,
    ) -> "Map":
        """A new map: this one with the recordings ``add`` added and the sources ``remove`` taken
        out (names as `info` lists them, file names, or SHA-256 prefixes), as ``omniloc map
        update`` makes it, byte for byte. Only the new recordings are described; the stored
        hyperparameters are kept unless ``retune``. ``date`` (YYYY-MM-DD, default today in UTC)
        is recorded for the added recordings. This map is unchanged. Raises `MapError`."""
        if date is None:
            date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
        native = self._native.update(
            [os.fspath(p) for p in add], [str(r) for r in remove], retune, allow_other_camera, date
        )
        return Map(native)

    def info(self) -> Dict[str, Any]:
        """The map's document: configuration, sources, zones, chosen hyperparameters, sizes."""
        return json.loads(self._native.document())

    def summary(self) -> str:
        """What ``omniloc map info`` prints."""
        return self._native.summary()

    @property
    def descriptor(self) -> Dict[str, Any]:
        """The map's descriptor configuration: queries must be described with it."""
        return json.loads(self._native.descriptor_config())

    @property
    def calibration(self) -> Optional[Calibration]:
        """The camera of the map's training images (None for a map of descriptor logs)."""
        c = self._native.calibration()
        return None if c is None else Calibration(json.loads(c))

    def arrays(self):
        """The map images' descriptors (N, D) float32 and poses (N, 3): x, y, heading."""
        return self._native.arrays()

    def localize(
        self,
        log: Optional[PathLike] = None,
        *,
        images: Optional[np.ndarray] = None,
        descriptors: Optional[np.ndarray] = None,
        calibration: Union[Calibration, Dict[str, Any], None] = None,
        method: str = "hierarchical",
        min_confidence: Optional[float] = None,
        limit: Optional[int] = None,
        allow_other_camera: bool = False,
    ) -> np.ndarray:
        """Localizes each image on its own. Give one of:

        * `log`: an image or descriptor log; the estimates equal ``omniloc localize``'s for it;
        * `images`: RGB uint8 (N, H, W, 3) of the map's camera (or of `calibration`);
        * `descriptors`: float32 (N, D) made with the map's descriptor (`Map.descriptor`).

        `method`: ``hierarchical`` (default), ``global-nn``, ``nearest-representative``,
        ``visual-compass`` (images only). Estimates whose confidence is below `min_confidence`
        are marked rejected. Returns a structured array (`ESTIMATE_DTYPE`), one row per image.
        """
        given = [x is not None for x in (log, images, descriptors)]
        if sum(given) != 1:
            raise InputError("give one of log, images or descriptors")
        if log is not None:
            text, warnings = self._native.localize_log(
                os.fspath(log), method, min_confidence, limit, allow_other_camera
            )
            _warn(warnings)
            return estimates_from_json(text)
        if images is not None:
            mine = self._native.calibration()
            text = self._native.localize_images(
                _images(images), _calibration_json(calibration, mine), method, min_confidence
            )
            return estimates_from_json(text)
        d = np.ascontiguousarray(descriptors, dtype=np.float32)
        if d.ndim == 1:
            d = d[None]
        return estimates_from_json(self._native.localize_descriptors(d, method, min_confidence))

    def track(
        self,
        log: PathLike,
        *,
        mode: str = "causal",
        strict: bool = False,
        particles: Optional[int] = None,
        temperature: Optional[float] = None,
        seed: int = 1,
        method: str = "hierarchical",
        min_confidence: Optional[float] = None,
        limit: Optional[int] = None,
        single_image: bool = False,
    ) -> np.ndarray:
        """Tracks a log as a sequence: a particle filter moved by the log's odometry (with the
        map's odometry noise) and weighed by each image's descriptor distances to the map.

        `mode`: ``causal`` (each estimate from the frames up to it, as a robot online) or
        ``smoothed`` (from the whole log). `strict` refuses a log without odometry instead of
        tracking it with a wide constant-position model. `particles` and `temperature` default to
        the measured ones; the same `seed` gives the same estimates. Returns the tracked
        estimates (`ESTIMATE_DTYPE`); with `single_image`, the single-image ones before them, as
        ``omniloc localize --track`` writes both.
        """
        text, warnings = self._native.localize_log(
            os.fspath(log), method, min_confidence, limit, False, mode, strict, particles, temperature, seed
        )
        _warn(warnings)
        est = estimates_from_json(text)
        return est if single_image else est[est["track"] != ""]

    def __repr__(self) -> str:
        d = self.info()
        return f"<omniloc.Map {d['images']} images, {len(d['zone_names'])} zones, {d['config']['rough']}>"


def _warn(warnings: Iterable[str]) -> None:
    import warnings as w

    for message in warnings:
        w.warn(message, stacklevel=3)


def read_estimates(paths: Union[PathLike, Sequence[PathLike]]) -> np.ndarray:
    """The estimates of estimates logs (``omniloc localize -o``) or ``--out-dir`` folders, in the
    order ``omniloc report`` reads them."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    text, _failed = _native.gather([os.fspath(p) for p in paths])
    return estimates_from_json(text)


def report(estimates: Union[np.ndarray, PathLike, Sequence[PathLike]]) -> Dict[str, Any]:
    """The report of estimates (hit ratios, errors, per-zone figures, confusion, coverage), as
    ``omniloc report --json`` prints it: the estimates pooled at the top, one report per source
    log under ``logs``, and with tracking the single-image ones under ``single_image``. Give a
    structured array from `Map.localize`/`Map.track`, or estimates logs and ``--out-dir``
    folders (then inputs that failed are listed under ``failed``)."""
    if isinstance(estimates, np.ndarray):
        return json.loads(_native.report(estimates_to_json(estimates)))
    if isinstance(estimates, (str, os.PathLike)):
        estimates = [estimates]
    text, failed = _native.gather([os.fspath(p) for p in estimates])
    out = json.loads(_native.report(text))
    failed = json.loads(failed)
    if failed:
        out["failed"] = failed
    return out
