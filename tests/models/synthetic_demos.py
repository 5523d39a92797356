"""Demo files in the layout ``gdbench demos`` and ``gdbench sidecars`` write, with synthetic content:
the native training path's fast tests read them without a simulator (the slow module
``test_gaussiandream_train`` trains on real recorded demos)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

SIZE = 32
INSTRUCTION = "pick up the alphabet soup and place it in the basket"


def write_demo_file(path: Path, demos: int = 2, steps: int = 24, size: int = SIZE, seed: int = 0,
                    noise: float = 0.0, recorded_by: str | None = "gdbench test", sidecars: bool = True) -> Path:
    """``demos`` demos of ``steps`` steps at ``size`` px: a textured plane at about 1 m seen by a
    static camera, a bright square moving right (the one-step flow 0.2 pixels), actions and,
    with ``noise`` > 0, different ``executed_actions`` (DART files)."""
    import h5py

    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    K = np.array([[size * 0.9, 0, (size - 1) / 2], [0, size * 0.9, (size - 1) / 2], [0, 0, 1]])
    with h5py.File(path, "w") as f, (h5py.File(path.with_suffix(".sidecars.hdf5"), "w") if sidecars
                                     else _Null()) as sc:
        data = f.create_group("data")
        data.attrs.update({"task": path.stem, "instruction": INSTRUCTION, "image_size": size,
                           "image_orientation": "raw", "action_noise": noise})
        if recorded_by is not None:
            data.attrs["recorded_by"] = recorded_by
        for d in range(demos):
            g = data.create_group(f"demo_{d}")
            base = rng.integers(0, 255, (size, size, 3), dtype=np.uint8)
            rgb = np.repeat(base[None], steps, axis=0)
            for t in range(steps):
                x = (4 + t) % (size - 6)
                rgb[t, 10:16, x:x + 6] = 255
            g.create_dataset("obs/agentview_rgb", data=rgb)
            g.create_dataset("obs/eye_in_hand_rgb", data=rng.integers(0, 255, (steps, size, size, 3), dtype=np.uint8))
            depth = 1.0 + 0.005 * rng.random((steps, size, size, 1))
            g.create_dataset("obs/agentview_depth", data=depth.astype(np.float32))
            g.create_dataset("obs/ee_pos", data=rng.normal(size=(steps, 3)))
            g.create_dataset("obs/ee_ori", data=rng.normal(size=(steps, 3)))
            g.create_dataset("obs/gripper_states", data=rng.random((steps, 2)) * 0.04)
            actions = np.clip(rng.normal(scale=0.3, size=(steps, 7)), -1, 1)
            g.create_dataset("actions", data=actions)
            if noise > 0:
                g.create_dataset("executed_actions", data=np.clip(actions + rng.normal(scale=noise, size=actions.shape),
                                                                  -1, 1))
            g.create_dataset("cameras/agentview/intrinsics", data=K)
            g.attrs.update({"task": path.stem, "instruction": INSTRUCTION, "num_samples": steps})
            if sidecars:
                flow = np.zeros((steps - 1, size, size, 2), np.float32)
                flow[..., 0] = 0.2 + 0.01 * seed  # pixels: within the velocity head's range
                sc.create_dataset(f"demo_{d}/agentview/flow", data=flow)
                sc.create_dataset(f"demo_{d}/agentview/mask", data=np.ones((steps - 1, size, size), bool))
    return path


class _Null:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None
