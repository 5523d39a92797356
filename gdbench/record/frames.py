"""When and how large recorders' frames are (shared by the hook, videos and rerun recordings)."""

from __future__ import annotations

VIEW_SIZE = 128  # recorders' render size (independent of what the policy is rendered at)
FRAME_EVERY = 2  # a frame every 2nd control step (10 fps at 20 Hz): half the render cost of every step
