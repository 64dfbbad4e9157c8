"""gmmx: Gaussian mixture model maps for communication-efficient 3D exploration.

Python bindings of the gmmx C++ library (Tabib et al., RSS 2019): fit a LiDAR scan to the occupied
and free GMMs of a keyframe, build and query a keyframe map, sample it, reconstruct occupancy,
encode link messages, simulate scans and run explorations. Arrays are numpy arrays (points N x 3
float32, poses 4 x 4 float64). Configs are dicts with the keys of ``gmmx <command> --dump-config``;
a dict may give only some keys, and unknown keys or wrong types raise ValueError naming the key.
Long calls release the GIL.
"""

import json as _json
from dataclasses import dataclass as _dataclass
from typing import Any, Dict, List, Optional, Sequence

import numpy as _np

from . import _gmmx
from ._gmmx import (  # noqa: F401  (re-exported)
    Gmm,
    Keyframe,
    Occupancy,
    Runtime,
    __version__,
    decode_keyframe,
    encode_keyframe,
    load_map,
    read_point_cloud,
    sample,
    save_map,
)

__all__ = [
    "Gmm", "Keyframe", "Map", "Occupancy", "Runtime", "SubmapKeyframe", "__version__", "build_info",
    "decode_keyframe", "default_config", "encode_keyframe", "explore", "fit_scan", "load_map",
    "read_point_cloud", "sample", "save_map", "simulate_scan",
]


def _config_json(config: Optional[Dict[str, Any]]) -> str:
    if config is None:
        return ""
    if not isinstance(config, dict):
        raise TypeError("config must be a dict (or None), got " + type(config).__name__)
    return _json.dumps(config)


def default_config(command: str) -> Dict[str, Any]:
    """The default config of 'fit', 'explore', 'onboard', 'lidar' or 'reconstruction' as a dict."""
    return _json.loads(_gmmx._default_config(command))


def build_info() -> Dict[str, Any]:
    """Version, git revision, build type, arch (what the build targets), the CPU fallback's ISA levels
    (compiled_isas) and the one it runs (isa, chosen at run time or by GMMX_ISA; isa_simd its vector
    ISA), OpenCL support, this CPU's features."""
    return _gmmx._build_info()


def fit_scan(points, pose=None, config: Optional[Dict[str, Any]] = None, runtime: Optional[Runtime] = None,
             id: int = 0, t: float = 0.0) -> Keyframe:
    """Fits one scan to a keyframe's occupied and free GMMs (Section IV-A), as ``gmmx fit`` does.

    points: (N, 3) returns in the sensor frame, in scan order (C-ordered float32 is copied once
    into the scan; other dtypes are converted first). pose: 4 x 4 sensor-to-world transform (default identity). config: a
    dict like ``default_config('fit')`` ({'sensor': {...}, 'mapping': {...}}).
    """
    return _gmmx._fit_scan(points, None if pose is None else _np.asarray(pose, dtype=_np.float64),
                           _config_json(config), runtime, id, t)


@_dataclass
class SubmapKeyframe:
    """The components of one keyframe that a submap query selected."""

    keyframe_index: int
    id: int
    occupied: Gmm
    free: Gmm
    occupied_index: _np.ndarray  # indices of the selected components in the keyframe's occupied GMM
    free_index: _np.ndarray


class Map(_gmmx._Map):
    """The keyframe GMM map: keyframes in arrival order, submap queries, reconstruction, files.

    config: a dict like ``default_config('onboard')``; its 'map' (keyframe box, submap query) and
    'sensor' (r_max, inverse sensor model of reconstructions) parts are used.
    """

    def __init__(self, config: Optional[Dict[str, Any]] = None):
        super().__init__(_config_json(config))

    @classmethod
    def load(cls, path: str, config: Optional[Dict[str, Any]] = None) -> "Map":
        """A map holding the keyframes of a .gmmx file."""
        m = cls(config)
        for k in load_map(path):
            m.add(k)
        return m

    def save(self, path: str) -> None:
        """Writes the keyframes as a .gmmx file (link format)."""
        save_map(path, self.keyframes)

    def submap(self, min: Sequence[float], max: Sequence[float], runtime: Optional[Runtime] = None) -> List[SubmapKeyframe]:
        """The components relevant to the box [min, max] (Section IV-B): per keyframe, those whose
        segment from the sensor origin to the mean meets the box grown by the map's margin."""
        return [SubmapKeyframe(*k) for k in self._submap(list(min), list(max), runtime)]

    def reconstruct(self, min: Sequence[float], max: Sequence[float], resolution: float = 0.2,
                    options: Optional[Dict[str, Any]] = None, runtime: Optional[Runtime] = None) -> Occupancy:
        """Occupancy of the box [min, max] at `resolution` metres, by sampling the GMMs and ray tracing
        the samples to their keyframe's origin. options: a dict like ``default_config('reconstruction')``."""
        return _gmmx._reconstruct(self, list(min), list(max), resolution, _config_json(options), runtime)


def simulate_scan(world: str = "cave", pose=None, start: int = 0, seed: int = 1,
                  lidar: Optional[Dict[str, Any]] = None, runtime: Optional[Runtime] = None):
    """One simulated LiDAR scan in a built-in world (see ``gmmx worlds``) or a mesh file.

    pose: 4 x 4 sensor-to-world transform; None: the world's start pose `start`. lidar: a dict like
    ``default_config('lidar')``. Returns (points (N, 3) float32 in the sensor frame, pose 4 x 4).
    """
    return _gmmx._simulate_scan(world, None if pose is None else _np.asarray(pose, dtype=_np.float64), start, seed,
                                _config_json(lidar), runtime)


def explore(world: str = "cave", start: int = 0, config: Optional[Dict[str, Any]] = None, out: Optional[str] = None,
            runtime: Optional[Runtime] = None) -> Dict[str, Any]:
    """Runs one simulated exploration (step mode) and returns its summary (the keys of summary.json).

    config: a dict like ``default_config('explore')``, e.g. {'duration_s': 30, 'onboard': {'mode': 'og'}}.
    out: a directory for the CSVs and summary.json (None: nothing is written).
    """
    return _json.loads(_gmmx._explore(world, start, _config_json(config), out or "", runtime))
