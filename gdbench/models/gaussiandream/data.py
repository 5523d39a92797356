"""Training samples from ``gdbench demos`` files and their ``gdbench sidecars``.

A sample is one step ``t`` of one demo:

- **policy inputs**, exactly as the episode runner hands them to the native policy at a query
  step ``t`` (``gdbench`` convention, robosuite's raw orientation, the demo's render size): the
  agent view at ``t - 10, t - 5, t`` (clamped to the first frame, as the runner pads), the wrist
  view at ``t``, the 8-D state, the instruction; and the action chunk ``t .. t + chunk - 1``
  (the last action repeated past the end);
- **Gaussian targets** for the agent view (whose camera is static), flipped to the upright image
  the intrinsics describe: the current frame and depth at the render size, the depth at the
  decoder's map size, and for each horizon ``D`` the future frame and depth and the pseudo scene
  flow ``t -> t + D`` with its validity mask. The ``D``-step flow chains the sidecars' one-step
  Farneback flows (bilinear at the moving pixel, masks and-ed), samples the depth of ``t + D``
  at the end pixel and back-projects both ends with the intrinsics (camera frame, metres).
  Horizons past the demo's end are masked out.

Everything is held in memory at reduced resolution (uint8 images, float16 maps).
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.errors import DataError
from gdbench.geometry import DEPTH_RANGE, backproject, bilinear


def scaled_intrinsics(K: np.ndarray, src: int, dst: int) -> np.ndarray:
    """Intrinsics of a square image resized from ``src`` to ``dst`` pixels (pixel centres kept)."""
    s = dst / src
    out = np.array(K, dtype=np.float64)
    out[0, 0] *= s
    out[1, 1] *= s
    out[0, 2] = (K[0, 2] + 0.5) * s - 0.5
    out[1, 2] = (K[1, 2] + 0.5) * s - 0.5
    return out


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

    def __len__(self) -> int:
        return len(self.actions)


class DemoData:
    """All demos of a folder (``<suite>/<task>.hdf5`` with optional ``.sidecars.hdf5``) in memory."""

    def __init__(self, root: Path | str, image_size: int, map_size: int, render_size: int,
                 with_targets: bool, tasks: tuple[str, ...] = (), max_demos: int | None = None) -> None:
        import h5py

        root = Path(root)
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*.hdf5")
                                                      if not p.name.endswith(".sidecars.hdf5"))
        if tasks:
            files = [f for f in files if f.stem in tasks]
        if not files:
            raise DataError(f"no demo files (*.hdf5) under {root}; record them with `gdbench demos`")
        self.image_size, self.map_size, self.render_size = image_size, map_size, render_size
        self.demos: list[Demo] = []
        self.K_map: np.ndarray | None = None
        self.K_render: np.ndarray | None = None
        self.sources: list[str] = []
        for f in files:
            side = f.with_suffix(".sidecars.hdf5")
            if with_targets and not side.is_file():
                raise DataError(f"{f}: no sidecars ({side.name}); compute them with `gdbench sidecars {f.parent}`")
            with h5py.File(f, "r") as src, (h5py.File(side, "r") if with_targets else nullcontext()) as sc:
                data = src["data"]
                names = sorted((k for k in data if k.startswith("demo_")), key=lambda k: int(k.split("_")[1]))
                for name in names[:max_demos]:
                    self.demos.append(self._load(data, name, sc if with_targets else None, f))
                self.sources.append(f"{f} ({len(names[:max_demos])} demos)")
        self.index = np.array([(i, t) for i, d in enumerate(self.demos) for t in range(len(d))], dtype=np.int64)
        acts = np.concatenate([d.actions for d in self.demos])
        states = np.concatenate([d.state for d in self.demos])
        self.norm = {"action_mean": acts.mean(0), "action_std": np.maximum(acts.std(0), 1e-2),
                     "state_mean": states.mean(0), "state_std": np.maximum(states.std(0), 1e-2)}

    def _load(self, data: Any, name: str, sc: Any, f: Path) -> Demo:
        from gdbench.geometry import raw_view

        g = data[name]
        orientation = str(data.attrs.get("image_orientation", "raw"))  # official demos: as openpi's client sees them
        agent = raw_view(g["obs/agentview_rgb"][()], orientation)
        if agent.shape[1] != self.image_size:
            raise DataError(f"{f}:{name}: images are {agent.shape[1]} px, the model's image_size is "
                            f"{self.image_size}; record demos with --image-size {self.image_size} (inference "
                            f"renders at the model's size, so training must see the same pixels)")
        state = np.concatenate([g["obs/ee_pos"][()], g["obs/ee_ori"][()], g["obs/gripper_states"][()]], axis=1)
        d = Demo(task=str(g.attrs.get("task", data.attrs.get("task", ""))),
                 instruction=str(g.attrs.get("instruction", data.attrs.get("instruction", ""))),
                 agent=agent, wrist=raw_view(g["obs/eye_in_hand_rgb"][()], orientation), state=state.astype(np.float32),
                 actions=g["actions"][()].astype(np.float32))
        if sc is None:
            return d
        if name not in sc:
            raise DataError(f"{f}: {name} has no sidecars yet; run `gdbench sidecars {f.parent}` to finish them")
        s, m, r = self.image_size, self.map_size, self.render_size
        K = g["cameras/agentview/intrinsics"][()]
        if self.K_map is None:
            self.K_map, self.K_render = scaled_intrinsics(K, s, m), scaled_intrinsics(K, s, r)
        up = agent[:, ::-1]  # upright rows, as the intrinsics
        depth = raw_view(g["obs/agentview_depth"][()], orientation)[..., 0][:, ::-1].astype(np.float32)
        flow = sc[f"{name}/agentview/flow"][()].astype(np.float32)[:, ::-1]
        flow[..., 1] *= -1.0  # rows counted from the top now
        mask = sc[f"{name}/agentview/mask"][()][:, ::-1]
        d.rgb_r = _resize(up, r)
        d.depth_r = _resize(depth, r).astype(np.float16)
        d.depth_m = _resize(depth, m).astype(np.float16)
        if len(flow):
            d.flow_m = (_resize(flow, m, "linear") * (m / s)).astype(np.float16)
            d.mask_m = _resize(mask.astype(np.float32), m) > 0.999
        else:
            d.flow_m = np.zeros((0, m, m, 2), np.float16)
            d.mask_m = np.zeros((0, m, m), bool)
        return d

    # ------------------------------------------------------------------ samples
    def __len__(self) -> int:
        return len(self.index)

    def batch(self, rows: np.ndarray, chunk: int, history: tuple[int, ...], horizons: int,
              rng: np.random.Generator, shift: int = 0, targets: bool = False, max_flow: float = np.inf
              ) -> dict[str, np.ndarray]:
        """The samples of ``rows`` (indices into :attr:`index`) as stacked arrays; ``max_flow`` the
        velocity head's range per horizon step (metres)."""
        out: dict[str, list[Any]] = {}
        for row in rows:
            i, t = self.index[row]
            for k, v in self.sample(self.demos[i], int(t), chunk, history, horizons, rng, shift, targets,
                                    max_flow).items():
                out.setdefault(k, []).append(v)
        return {k: np.stack(v) if not isinstance(v[0], str) else v for k, v in out.items()}  # type: ignore[misc]

    def sample(self, d: Demo, t: int, chunk: int, history: tuple[int, ...], horizons: int,
               rng: np.random.Generator, shift: int = 0, targets: bool = False, max_flow: float = np.inf
               ) -> dict[str, Any]:
        n = len(d)
        frames = np.stack([d.agent[max(t - o, 0)] for o in history])
        wrist = d.wrist[t]
        if shift:  # the same random shift for the whole history (pad by replication, crop)
            dy, dx = rng.integers(0, 2 * shift + 1, size=2)
            frames = _shift(frames, shift, int(dy), int(dx))
            dy, dx = rng.integers(0, 2 * shift + 1, size=2)
            wrist = _shift(wrist[None], shift, int(dy), int(dx))[0]
        idx = np.minimum(np.arange(t, t + chunk), n - 1)
        s: dict[str, Any] = {"frames": frames, "wrist": wrist, "state": d.state[t], "actions": d.actions[idx],
                             "prompt": d.instruction}
        if not targets:
            return s
        assert d.rgb_r is not None and d.depth_r is not None and d.depth_m is not None
        m = self.map_size
        fut = np.minimum(np.arange(t + 1, t + horizons + 1), n - 1)
        s.update({"rgb_cur": d.agent[t][::-1].copy(), "rgb_r": d.rgb_r[t], "depth_r": d.depth_r[t].astype(np.float32),
                  "depth_m": d.depth_m[t].astype(np.float32), "rgb_fut": d.rgb_r[fut],
                  "depth_fut": d.depth_r[fut].astype(np.float32),
                  "horizon_ok": (np.arange(t + 1, t + horizons + 1) <= n - 1)})
        flows, masks = [], []
        for h in range(1, horizons + 1):
            if t + h <= n - 1:
                f3d, ok = chained_scene_flow(d, t, h, self.K_map, max_flow * h)  # type: ignore[arg-type]
            else:
                f3d, ok = np.zeros((m, m, 3), np.float32), np.zeros((m, m), bool)
            flows.append(f3d)
            masks.append(ok)
        s["flow3d"], s["flow_mask"] = np.stack(flows), np.stack(masks)
        return s


def _shift(imgs: np.ndarray, pad: int, dy: int, dx: int) -> np.ndarray:
    p = np.pad(imgs, ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    h, w = imgs.shape[1:3]
    return p[:, dy:dy + h, dx:dx + w]


def chained_scene_flow(d: Demo, t: int, horizon: int, K: np.ndarray, max_flow: float = np.inf,
                       depth_range: tuple[float, float] = DEPTH_RANGE) -> tuple[np.ndarray, np.ndarray]:
    """Pseudo scene flow ``t -> t + horizon`` at the map size (camera frame, metres) and its mask.

    Beside the sidecars' validity, a vector with a component beyond ``max_flow`` (the velocity
    head's range at this horizon) is invalid: those are depth edges, where the flowed pixel samples
    a mix of foreground and background depth, not motion."""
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

