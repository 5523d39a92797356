"""Training samples from ``gdbench demos`` files and their ``gdbench sidecars``.

A sample is one step ``t`` of one demo:

- **policy inputs**, exactly as the episode runner hands them to the native policy at a query
  step ``t`` (``gdbench`` convention, robosuite's raw orientation, the demo's render size, resized
  to the model's ``image_size`` by :func:`resize_frames` when the demos were recorded larger, e.g.
  at an official suite's 256 px: the checkpoint records that size, and the native policy asks the
  suite for it and resizes the same way): the agent view at ``t - 10, t - 5, t`` (clamped to the
  first frame, as the runner pads), the wrist view at ``t``, the 8-D state, the instruction; and
  the action chunk ``t .. t + chunk - 1`` (the last action repeated past the end). The actions are the file's ``actions``: the executed
  ones, or with ``gdbench demos --noise`` the expert's clean labels (DART), never
  ``executed_actions``;
- **Gaussian targets** for the agent view (whose camera is static), from the frames as recorded,
  flipped to the upright image the intrinsics describe: the current frame and depth at the render
  size, the depth at the decoder's map size, and for each horizon ``D`` the future frame and depth and the pseudo scene
  flow ``t -> t + D`` with its validity mask. The ``D``-step flow chains the sidecars' one-step
  Farneback flows (bilinear at the moving pixel, masks and-ed), samples the depth of ``t + D``
  at the end pixel and back-projects both ends with the intrinsics (camera frame, metres).
  Horizons past the demo's end are masked out.

``frame_stride`` K makes every K-th step of each demo a sample (``t = 0, K, 2K, ...``); its
history, chunk and targets still come from the full-rate demo, so a sample is what it is at
stride 1, there are only fewer of them (more epochs per CPU minute over distinct states).

The data path is built to keep a GPU busy: every demo lives in one array per field (uint8
images, float16 maps), so a batch is a few vectorised gathers (history, chunks, the random-shift
crops as clamped index grids) rather than a Python loop over samples; the chained scene flows of
every sample and horizon are computed once at load time, in one vectorised chain per block of
samples (float16, like the maps they come from), when they fit ``flow_cache_gb``; otherwise each
batch computes its own with the same function, so both give the same numbers.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.errors import DataError
from gdbench.geometry import DEPTH_RANGE, backproject, bilinear

FLOW_BLOCK = 32  # samples per vectorised chain when precomputing the flows
FLOW_STORE_UNIT = 0.01  # the flows are held in float16 centimetres (in metres many would be subnormal)


def scaled_intrinsics(K: np.ndarray, src: int, dst: int) -> np.ndarray:
    """Intrinsics of a square image resized from ``src`` to ``dst`` pixels (pixel centres kept)."""
    s = dst / src
    out = np.array(K, dtype=np.float64)
    out[0, 0] *= s
    out[1, 1] *= s
    out[0, 2] = (K[0, 2] + 0.5) * s - 0.5
    out[1, 2] = (K[1, 2] + 0.5) * s - 0.5
    return out


def resize_frames(frames: np.ndarray, size: int) -> np.ndarray:
    """Frames (..., S, S, 3) uint8 resized to ``size`` px (OpenCV's area average): the one resize of a
    model's input, in training (demos recorded at another size) and at inference alike."""
    a = np.asarray(frames)
    if a.shape[-2] == size and a.shape[-3] == size:
        return a
    flat = a.reshape(-1, *a.shape[-3:])
    return _resize(flat, size).reshape(*a.shape[:-3], size, size, a.shape[-1])


def _resize(a: np.ndarray, size: int, interp: str = "area") -> np.ndarray:
    import cv2

    mode = {"area": cv2.INTER_AREA, "linear": cv2.INTER_LINEAR, "nearest": cv2.INTER_NEAREST}[interp]
    return np.stack([cv2.resize(np.ascontiguousarray(f), (size, size), interpolation=mode) for f in a])


@dataclass
class Demo:
    task: str
    instruction: str
    agent: np.ndarray  # (T, S, S, 3) uint8 raw
    wrist: np.ndarray  # (T, S, S, 3) uint8 raw
    state: np.ndarray  # (T, 8) float32
    actions: np.ndarray  # (T, 7) float32
    # Gaussian targets (upright), present when loaded with sidecars
    rgb_r: np.ndarray | None = None  # (T, R, R, 3) uint8 at the render size
    depth_r: np.ndarray | None = None  # (T, R, R) float16
    depth_m: np.ndarray | None = None  # (T, M, M) float16 at the map size
    flow_m: np.ndarray | None = None  # (T-1, M, M, 2) float16, map pixels, t -> t+1
    mask_m: np.ndarray | None = None  # (T-1, M, M) bool
    start: int = 0  # the demo's first row in DemoData's arrays (its fields are views of them)

    def __len__(self) -> int:
        return len(self.actions)


@dataclass(frozen=True)
class DemoFile:
    """One demo file read for training: its path, the demos used, whether its sidecars were read."""

    path: Path
    demos: int
    sidecars: bool


class DemoData:
    """All demos of a folder (``<suite>/<task>.hdf5`` with optional ``.sidecars.hdf5``) in memory.

    ``horizons`` and ``max_flow`` (the velocity head's range per horizon step, metres) fix the
    precomputed scene flows; ``frame_stride`` which steps are samples (module docstring)."""

    def __init__(self, root: Path | str, image_size: int, map_size: int, render_size: int,
                 with_targets: bool, tasks: tuple[str, ...] = (), max_demos: int | None = None, *,
                 frame_stride: int = 1, horizons: int = 5, max_flow: float = np.inf,
                 flow_cache_gb: float = 3.0) -> None:
        import time

        import h5py

        t0 = time.perf_counter()
        root = Path(root)
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*.hdf5")
                                                      if not p.name.endswith(".sidecars.hdf5"))
        if tasks:
            files = [f for f in files if f.stem in tasks]
        if not files:
            raise DataError(f"no demo files (*.hdf5) under {root}; record them with `gdbench demos`")
        if frame_stride <= 0:
            raise DataError(f"frame_stride must be positive, got {frame_stride}")
        self.image_size, self.map_size, self.render_size = image_size, map_size, render_size
        self.with_targets, self.frame_stride, self.horizons, self.max_flow = with_targets, frame_stride, horizons, max_flow
        self.K_map: np.ndarray | None = None
        self.K_render: np.ndarray | None = None
        self.input_size: int | None = None  # the demos' frame size (resized to image_size when it differs)
        # the demos each file contributes and their lengths: one array per field, filled demo by demo
        plan: list[tuple[Path, list[str]]] = []
        lengths: list[int] = []
        for f in files:
            side = f.with_suffix(".sidecars.hdf5")
            if with_targets and not side.is_file():
                raise DataError(f"{f}: no sidecars ({side.name}); compute them with `gdbench sidecars {f.parent}`")
            with h5py.File(f, "r") as src:
                data = src["data"]
                names = sorted((k for k in data if k.startswith("demo_")), key=lambda k: int(k.split("_")[1]))
                names = names[:max_demos]
                plan.append((f, names))
                lengths += [int(data[n]["actions"].shape[0]) for n in names]
        self.files = [DemoFile(f, len(names), with_targets) for f, names in plan]
        self.sources = [f"{f} ({len(names)} demos)" for f, names in plan]
        self.lengths = np.array(lengths, dtype=np.int64)
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)
        self._allocate(int(self.lengths.sum()))
        self.demos: list[Demo] = []
        for f, names in plan:
            side = f.with_suffix(".sidecars.hdf5")
            with h5py.File(f, "r") as src, (h5py.File(side, "r") if with_targets else nullcontext()) as sc:
                for name in names:
                    self.demos.append(self._load(src["data"], name, sc if with_targets else None, f,
                                                 int(self.starts[len(self.demos)])))
        self.index = np.array([(i, t) for i, d in enumerate(self.demos) for t in range(0, len(d), frame_stride)],
                              dtype=np.int64).reshape(-1, 2)
        self.instructions = [d.instruction for d in self.demos]
        self.norm = {"action_mean": self.actions.mean(0), "action_std": np.maximum(self.actions.std(0), 1e-2),
                     "state_mean": self.state.mean(0), "state_std": np.maximum(self.state.std(0), 1e-2)}
        self.flow_cache: tuple[np.ndarray, np.ndarray] | None = None
        if with_targets and self.flow_cache_bytes() <= flow_cache_gb * 1e9:
            self.flow_cache = self._precompute_flows()
        self.load_seconds = time.perf_counter() - t0

    def _allocate(self, n: int) -> None:
        s, m, r = self.image_size, self.map_size, self.render_size
        self.agent = np.zeros((n, s, s, 3), np.uint8)
        self.wrist = np.zeros((n, s, s, 3), np.uint8)
        self.state = np.zeros((n, 8), np.float32)
        self.actions = np.zeros((n, 7), np.float32)
        if self.with_targets:
            self.rgb_r = np.zeros((n, r, r, 3), np.uint8)
            self.depth_r = np.zeros((n, r, r), np.float16)
            self.depth_m = np.zeros((n, m, m), np.float16)
            self.flow_m = np.zeros((n, m, m, 2), np.float16)  # row t: t -> t + 1 (a demo's last row: none)
            self.mask_m = np.zeros((n, m, m), bool)

    def _load(self, data: Any, name: str, sc: Any, f: Path, start: int) -> Demo:
        from gdbench.geometry import raw_view

        g = data[name]
        orientation = str(data.attrs.get("image_orientation", "raw"))  # official demos: as openpi's client sees them
        agent = raw_view(g["obs/agentview_rgb"][()], orientation)
        size = int(agent.shape[1])
        if size < self.image_size:
            raise DataError(f"{f}:{name}: images are {size} px, the model's image_size is {self.image_size}: its "
                            f"input is resized down from the demos' frames, never up; record demos with "
                            f"--image-size {self.image_size} (or larger, e.g. the suite's own size)")
        if self.input_size is None:
            self.input_size = size
        elif size != self.input_size:
            raise DataError(f"{f}:{name}: images are {size} px, the demos before it {self.input_size} px; one "
                            f"training reads demos of one image size (record them with the same --image-size)")
        n = len(agent)
        sl = slice(start, start + n)
        # the model's input: the frames as recorded, resized once to image_size (inference resizes the same way)
        self.agent[sl] = resize_frames(agent, self.image_size)
        self.wrist[sl] = resize_frames(raw_view(g["obs/eye_in_hand_rgb"][()], orientation), self.image_size)
        self.state[sl] = np.concatenate([g["obs/ee_pos"][()], g["obs/ee_ori"][()], g["obs/gripper_states"][()]],
                                        axis=1)
        self.actions[sl] = g["actions"][()]  # clean labels in DART demos (never executed_actions)
        d = Demo(task=str(g.attrs.get("task", data.attrs.get("task", ""))),
                 instruction=str(g.attrs.get("instruction", data.attrs.get("instruction", ""))),
                 agent=self.agent[sl], wrist=self.wrist[sl], state=self.state[sl], actions=self.actions[sl],
                 start=start)
        if sc is None:
            return d
        if name not in sc:
            raise DataError(f"{f}: {name} has no sidecars yet; run `gdbench sidecars {f.parent}` to finish them")
        s, m, r = size, self.map_size, self.render_size  # the targets come from the frames as recorded
        K = g["cameras/agentview/intrinsics"][()]
        if self.K_map is None:
            self.K_map, self.K_render = scaled_intrinsics(K, s, m), scaled_intrinsics(K, s, r)
        up = agent[:, ::-1]  # upright rows, as the intrinsics
        depth = raw_view(g["obs/agentview_depth"][()], orientation)[..., 0][:, ::-1].astype(np.float32)
        flow = sc[f"{name}/agentview/flow"][()].astype(np.float32)[:, ::-1]
        flow[..., 1] *= -1.0  # rows counted from the top now
        mask = sc[f"{name}/agentview/mask"][()][:, ::-1]
        self.rgb_r[sl] = _resize(up, r)
        self.depth_r[sl] = _resize(depth, r)
        self.depth_m[sl] = _resize(depth, m)
        if len(flow):
            k = len(flow)
            self.flow_m[start:start + k] = _resize(flow, m, "linear") * (m / s)
            self.mask_m[start:start + k] = _resize(mask.astype(np.float32), m) > 0.999
        d.rgb_r, d.depth_r, d.depth_m = self.rgb_r[sl], self.depth_r[sl], self.depth_m[sl]
        d.flow_m, d.mask_m = self.flow_m[start:start + n - 1], self.mask_m[start:start + n - 1]
        return d

    # ------------------------------------------------------------------ scene flows
    def flow_cache_bytes(self) -> int:
        """Memory of the precomputed flows (float16 vectors and a mask for every sample and horizon)."""
        return len(self.index) * self.horizons * self.map_size ** 2 * (3 * 2 + 1)

    def _precompute_flows(self) -> tuple[np.ndarray, np.ndarray]:
        n, h, m = len(self.index), self.horizons, self.map_size
        flows, masks = np.zeros((n, h, m, m, 3), np.float16), np.zeros((n, h, m, m), bool)
        for a in range(0, n, FLOW_BLOCK):
            rows = np.arange(a, min(a + FLOW_BLOCK, n))
            flows[rows], masks[rows] = self._flows(rows, h, self.max_flow)
        return flows, masks

    def _flows(self, rows: np.ndarray, horizons: int, max_flow: float) -> tuple[np.ndarray, np.ndarray]:
        di, t = self.index[rows, 0], self.index[rows, 1]
        f3d, ok = chained_scene_flows(self.flow_m, self.mask_m, self.depth_m, self.starts[di] + t,
                                      self.lengths[di] - 1 - t, horizons, self.K_map, max_flow)  # type: ignore[arg-type]
        cm = f3d * np.float32(1.0 / FLOW_STORE_UNIT)
        cm[np.abs(cm) < 2.0 ** -14] = 0.0  # below 1e-6 m is no motion; float16 subnormals convert slowly
        return cm.astype(np.float16), ok

    # ------------------------------------------------------------------ samples
    def __len__(self) -> int:
        return len(self.index)

    def batch(self, rows: np.ndarray, chunk: int, history: tuple[int, ...], horizons: int,
              rng: np.random.Generator, shift: int = 0, targets: bool = False, max_flow: float | None = None,
              images: bool = True) -> dict[str, Any]:
        """The samples of ``rows`` (indices into :attr:`index`) as stacked arrays, gathered at once;
        ``max_flow`` the velocity head's range per horizon step (metres; default the loader's);
        ``images=False`` (a blind model): no frames (zero-length arrays) and no shift draws."""
        rows = np.asarray(rows, dtype=np.int64)
        di, t = self.index[rows, 0], self.index[rows, 1]
        start, last = self.starts[di], self.starts[di] + self.lengths[di] - 1
        g = start + t
        hist = start[:, None] + np.maximum(t[:, None] - np.asarray(history, dtype=np.int64)[None], 0)  # (B, T)
        if not images:
            frames = np.zeros((len(rows), 0, *self.agent.shape[1:]), np.uint8)
            wrist = np.zeros((len(rows), *self.agent.shape[1:]), np.uint8)[:, :0]
        elif shift:  # one random shift for the whole history, another for the wrist (edge replication: clamped indices)
            d = rng.integers(0, 2 * shift + 1, size=(len(rows), 4)) - shift
            frames = _shifted(self.agent, hist, d[:, 0], d[:, 1])
            wrist = _shifted(self.wrist, g[:, None], d[:, 2], d[:, 3])[:, 0]
        else:
            frames, wrist = self.agent[hist], self.wrist[g]
        s: dict[str, Any] = {"frames": frames, "wrist": wrist, "state": self.state[g],
                             "actions": self.actions[np.minimum(g[:, None] + np.arange(chunk), last[:, None])],
                             "demo": di, "prompt": [self.instructions[i] for i in di]}
        if not targets:
            return s
        steps = np.arange(1, horizons + 1)
        fut = np.minimum(g[:, None] + steps, last[:, None])
        s.update({"rgb_cur": self.agent[g][:, ::-1], "rgb_r": self.rgb_r[g], "depth_r": self.depth_r[g].astype(np.float32),
                  "depth_m": self.depth_m[g].astype(np.float32), "rgb_fut": self.rgb_r[fut],
                  "depth_fut": self.depth_r[fut].astype(np.float32), "horizon_ok": g[:, None] + steps <= last[:, None]})
        mf = self.max_flow if max_flow is None else max_flow
        if self.flow_cache is not None and horizons <= self.horizons and mf == self.max_flow:
            f3d, ok = self.flow_cache[0][rows, :horizons], self.flow_cache[1][rows, :horizons]
        else:
            f3d, ok = self._flows(rows, horizons, mf)
        s["flow3d"], s["flow_mask"] = f3d.astype(np.float32) * np.float32(FLOW_STORE_UNIT), ok
        return s

    def sample(self, d: Demo, t: int, chunk: int, history: tuple[int, ...], horizons: int,
               rng: np.random.Generator, shift: int = 0, targets: bool = False, max_flow: float | None = None
               ) -> dict[str, Any]:
        """One sample (step ``t`` of demo ``d``, sampled or not at this stride), as :meth:`batch` gives it."""
        i = next(k for k, x in enumerate(self.demos) if x is d)
        saved, cache = self.index, self.flow_cache
        try:  # a one-row index of its own, computed without the cache
            self.index, self.flow_cache = np.array([[i, t]], dtype=np.int64), None
            b = self.batch(np.zeros(1, np.int64), chunk, history, horizons, rng, shift, targets, max_flow)
        finally:
            self.index, self.flow_cache = saved, cache
        return {k: v[0] for k, v in b.items()}


def _shifted(images: np.ndarray, idx: np.ndarray, dy: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """``images[idx]`` (B, T, S, S, C) shifted by (dy, dx) per sample, borders replicated (as padding
    by ``shift`` with the edge values and cropping at ``shift + d``)."""
    s = images.shape[1]
    ar = np.arange(s)
    r = np.clip(ar[None] + dy[:, None], 0, s - 1)  # (B, S)
    c = np.clip(ar[None] + dx[:, None], 0, s - 1)
    rows = images[idx[:, :, None], r[:, None, :]]  # whole rows (contiguous copies), then the columns
    b, t = np.arange(len(idx))[:, None, None], np.arange(idx.shape[1])[None, :, None]
    return rows.swapaxes(2, 3)[b, t, c[:, None, :]].swapaxes(2, 3)


class _Bilinear:
    """Bilinear sampling of rows of (N, H, W, ...) maps at (B, H', W') real pixel coordinates, one
    map row per batch row: the arithmetic of :func:`gdbench.geometry.bilinear` (clamped inside;
    callers mask outside), with the weights and flat offsets computed once for every map sampled at
    the same points, and the maps read where they are (no copy of the rows)."""

    def __init__(self, u: np.ndarray, v: np.ndarray, h: int, w: int) -> None:
        u = np.clip(u, 0, w - 1)
        v = np.clip(v, 0, h - 1)
        u0, v0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
        u1, v1 = np.minimum(u0 + 1, w - 1), np.minimum(v0 + 1, h - 1)
        a, b = u - u0, v - v0
        self.weights = ((1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b)
        self.offsets = (v0 * w + u0, v0 * w + u1, v1 * w + u0, v1 * w + u1)
        self.hw = h * w

    def __call__(self, maps: np.ndarray, rows: np.ndarray) -> np.ndarray:
        flat = maps.reshape(len(maps) * self.hw, *maps.shape[3:])
        base = (rows * self.hw).reshape((-1,) + (1,) * (self.offsets[0].ndim - 1))
        out = None
        for wt, off in zip(self.weights, self.offsets, strict=True):
            x = flat[base + off]  # float16 maps times float64 weights: the float64 maps' values exactly
            term = (wt[..., None] if x.ndim > wt.ndim else wt) * x
            out = term if out is None else out + term
        return out  # type: ignore[return-value]


def _backproject(z: np.ndarray, K: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=-1)


def chained_scene_flows(flow_m: np.ndarray, mask_m: np.ndarray, depth_m: np.ndarray, g: np.ndarray,
                        left: np.ndarray, horizons: int, K: np.ndarray, max_flow: float = np.inf,
                        depth_range: tuple[float, float] = DEPTH_RANGE) -> tuple[np.ndarray, np.ndarray]:
    """:func:`chained_scene_flow` of a batch, every horizon ``1 .. horizons`` from one chain.

    ``flow_m`` (N, M, M, 2), ``mask_m`` (N, M, M), ``depth_m`` (N, M, M) the one-step maps of all
    demos end to end; ``g`` (B,) the rows of the samples' steps ``t``; ``left`` (B,) the steps left
    in each sample's demo after ``t`` (a horizon past it is masked). Returns (B, H, M, M, 3) float32
    and (B, H, M, M) bool; ``max_flow`` is per horizon step (the bound at horizon ``D`` is D times it)."""
    b, m, n = len(g), depth_m.shape[-1], len(depth_m)
    v, u = np.mgrid[0:m, 0:m].astype(np.float64)
    pu, pv = np.broadcast_to(u, (b, m, m)).copy(), np.broadcast_to(v, (b, m, m)).copy()
    ok = np.ones((b, m, m), bool)
    z0 = depth_m[g].astype(np.float64)
    near, far = depth_range
    ok0 = (z0 >= near) & (z0 <= far)
    x0 = _backproject(z0, K, u, v)
    f3d = np.zeros((b, horizons, m, m, 3), np.float32)
    mask = np.zeros((b, horizons, m, m), bool)
    for k in range(horizons):
        live = left >= k + 1  # the samples whose horizon k + 1 is in their demo
        if not live.any():
            break
        idx = np.minimum(g + k, n - 1)  # (a dead sample's row is any valid one: it is masked)
        at = _Bilinear(pu, pv, m, m)
        ok &= at(mask_m, idx) > 0.999
        f = at(flow_m, idx)
        pu, pv = pu + f[..., 0], pv + f[..., 1]
        ok &= (pu >= 0) & (pu <= m - 1) & (pv >= 0) & (pv <= m - 1)
        z1 = _Bilinear(pu, pv, m, m)(depth_m, np.minimum(g + k + 1, n - 1))
        okh = ok & ok0 & (z1 >= near) & (z1 <= far) & live[:, None, None]
        d = _backproject(z1, K, pu, pv) - x0
        okh &= np.abs(d).max(axis=-1) <= max_flow * (k + 1)
        f3d[:, k] = np.where(okh[..., None], d, 0.0)
        mask[:, k] = okh
    return f3d, mask


def chained_scene_flow(d: Demo, t: int, horizon: int, K: np.ndarray, max_flow: float = np.inf,
                       depth_range: tuple[float, float] = DEPTH_RANGE) -> tuple[np.ndarray, np.ndarray]:
    """Pseudo scene flow ``t -> t + horizon`` at the map size (camera frame, metres) and its mask.

    Beside the sidecars' validity, a vector with a component beyond ``max_flow`` (the velocity
    head's range at this horizon) is invalid: those are depth edges, where the flowed pixel samples
    a mix of foreground and background depth, not motion. (One sample, one horizon: the reference
    :func:`chained_scene_flows` computes batches by.)"""
    assert d.flow_m is not None and d.mask_m is not None and d.depth_m is not None
    m = d.depth_m.shape[-1]
    v, u = np.mgrid[0:m, 0:m].astype(np.float64)
    pu, pv = u.copy(), v.copy()
    ok = np.ones((m, m), bool)
    for k in range(horizon):
        f = d.flow_m[t + k].astype(np.float64)
        ok &= bilinear(d.mask_m[t + k].astype(np.float64), pu, pv) > 0.999
        fu, fv = bilinear(f[..., 0], pu, pv), bilinear(f[..., 1], pu, pv)
        pu, pv = pu + fu, pv + fv
        ok &= (pu >= 0) & (pu <= m - 1) & (pv >= 0) & (pv <= m - 1)
    z0 = d.depth_m[t].astype(np.float64)
    z1 = bilinear(d.depth_m[t + horizon].astype(np.float64), pu, pv)
    near, far = depth_range
    ok &= (z0 >= near) & (z0 <= far) & (z1 >= near) & (z1 <= far)
    f3d = backproject(z1, K, pu, pv) - backproject(z0, K, u, v)
    ok &= np.abs(f3d).max(axis=-1) <= max_flow
    return np.where(ok[..., None], f3d, 0.0).astype(np.float32), ok
