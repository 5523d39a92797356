"""Source of a researcher's own policy module, written to a temporary folder by the tests that
load it (``--policy mypolicies:make_linear``), as a user's package would be."""

SOURCE = '''
import numpy as np
from gdbench.policies.base import Requirements


class Linear:
    """A deterministic function of the LIBERO-convention observation, standing in for a model:
    one vectorised "forward pass" per call, batched or not."""

    def __init__(self, gain=0.5, chunk=10, history=(0,)):
        self.requirements = Requirements(cameras=("agentview", "robot0_eye_in_hand"), image_size=128,
                                         history=tuple(history), replan_every=5, convention="libero")
        self.gain, self.chunk = gain, chunk

    def reset(self, task):
        pass

    def _features(self, obs):
        img, wrist = obs["observation/image"], obs["observation/wrist_image"]
        T = len(self.requirements.history)
        want = (224, 224, 3) if T == 1 else (T, 224, 224, 3)
        if img.shape != want or wrist.shape != (224, 224, 3) or img.dtype != np.uint8:
            raise ValueError(f"unexpected images {img.shape} {img.dtype}, wrist {wrist.shape}")
        return np.concatenate([obs["observation/state"], img.reshape(-1, 3).mean(0) / 255.0,
                               wrist.reshape(-1, 3).mean(0) / 255.0, [len(obs["prompt"]) / 100.0]])

    def act_batch(self, obs, tasks=None, states=None):
        F = np.stack([self._features(o) for o in obs])                       # B x k
        W = np.sin(np.arange(7 * F.shape[1], dtype=np.float64).reshape(7, F.shape[1]))
        a = np.tanh(self.gain * (W[None] * F[:, None, :]).sum(-1))         # B x 7, row-wise sums
        ramp = np.linspace(1.0, 0.5, self.chunk)[None, :, None]
        return list(np.clip(ramp * a[:, None, :], -1.0, 1.0))

    def act(self, obs):
        return self.act_batch([obs])[0]

    def close(self):
        pass


def make_linear(gain=0.5, chunk=10, history=[0]):
    return Linear(gain, chunk, history)


class KitchenLinear(Linear):
    """The same for the RoboCasa convention (three flipped 128 x 128 views, 16-D state, 12-D actions)."""

    def __init__(self, gain=0.5, chunk=10, history=(0,)):
        self.requirements = Requirements(
            cameras=("robot0_agentview_left", "robot0_agentview_right", "robot0_eye_in_hand"), image_size=128,
            history=tuple(history), replan_every=5, convention="robocasa")
        self.gain, self.chunk = gain, chunk

    def _features(self, obs):
        T = len(self.requirements.history)
        img, right, wrist = obs["observation/image"], obs["observation/image_right"], obs["observation/wrist_image"]
        want = (128, 128, 3) if T == 1 else (T, 128, 128, 3)
        if img.shape != want or right.shape != (128, 128, 3) or wrist.shape != (128, 128, 3):
            raise ValueError(f"unexpected images {img.shape}, right {right.shape}, wrist {wrist.shape}")
        if obs["observation/state"].shape != (16,):
            raise ValueError(f"unexpected state {obs['observation/state'].shape}")
        return np.concatenate([obs["observation/state"], img.reshape(-1, 3).mean(0) / 255.0,
                               right.reshape(-1, 3).mean(0) / 255.0, wrist.reshape(-1, 3).mean(0) / 255.0])

    def act_batch(self, obs, tasks=None, states=None):
        F = np.stack([self._features(o) for o in obs])
        W = np.sin(np.arange(12 * F.shape[1], dtype=np.float64).reshape(12, F.shape[1]))
        a = np.tanh(self.gain * (W[None] * F[:, None, :]).sum(-1))
        a[:, 4] = -1.0  # arm mode
        ramp = np.linspace(1.0, 0.5, self.chunk)[None, :, None]
        return list(np.clip(ramp * a[:, None, :], -1.0, 1.0))


def make_kitchen_linear(gain=0.5, chunk=10, history=[0]):
    return KitchenLinear(gain, chunk, history)
'''
