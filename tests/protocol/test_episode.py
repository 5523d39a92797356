"""The episode runner: frame history, render-on-demand, error recording, determinism of policies."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import gdbench.sim  # noqa: F401 - headless GL backend first
from gdbench.families import load_suite
from gdbench.families.gym import make_env
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.protocol.episode import run_episode

SUITE, TASK = "libero_spatial", "table_center"


class RecordingPolicy:
    """Moves the arm a little and keeps every observation it was sent."""

    def __init__(self, history: tuple[int, ...], chunk: int = 5, fail_at: int | None = None) -> None:
        self.requirements = Requirements(cameras=("agentview",), image_size=32, history=history, replan_every=5,
                                         convention="gdbench")
        self.chunk, self.fail_at = chunk, fail_at
        self.seen: list[dict[str, Any]] = []

    def reset(self, task: TaskInfo) -> None:
        self.rng = np.random.default_rng(task.seed)
        self.seen.clear()

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        if self.fail_at is not None and len(self.seen) == self.fail_at:
            raise RuntimeError("policy exploded on purpose")
        self.seen.append(obs)
        a = self.rng.uniform(-0.6, 0.6, (self.chunk, 7))
        a[:, 6] = -1
        return a


@pytest.fixture(scope="module")
def env():
    e = make_env(SUITE, TASK, cameras=("agentview",), image_size=32)
    e.max_episode_steps = e.task.settle_steps + 40  # a 40-step budget keeps these tests quick
    yield e
    e.close()


@pytest.fixture(scope="module")
def task():
    return load_suite(SUITE).task(TASK)


def test_history_stack_holds_the_frames_at_the_offsets(env, task) -> None:
    pol = RecordingPolicy(history=(10, 5, 0))
    res = run_episode(env, pol, task, 0, "recording")
    assert res.error is None, res.error
    stacks = [o["agentview_image"] for o in pol.seen]
    assert len(stacks) == 40 // 5
    assert all(s.shape == (3, 32, 32, 3) for s in stacks)
    # first query: no past yet, padded with the earliest frame
    assert np.array_equal(stacks[0][0], stacks[0][2]) and np.array_equal(stacks[0][1], stacks[0][2])
    for k in range(1, len(stacks)):
        assert np.array_equal(stacks[k][1], stacks[k - 1][2]), k  # t-5 is the previous query's frame
        if k >= 2:
            assert np.array_equal(stacks[k][0], stacks[k - 2][2]), k  # t-10
        assert not np.array_equal(stacks[k][2], stacks[k - 1][2]), k  # the arm moved
    assert "privileged" not in pol.seen[0]  # not asked for, not sent


def test_only_read_frames_are_rendered(env, task, monkeypatch) -> None:
    calls: list[tuple[str, ...] | None] = []
    original = type(env).observe

    def counting(self, cameras=None):
        calls.append(cameras)
        return original(self, cameras)

    monkeypatch.setattr(type(env), "observe", counting)
    pol = RecordingPolicy(history=(10, 5, 0))
    run_episode(env, pol, task, 1, "recording")
    rendered = [c for c in calls if c is None or c]  # None renders every configured camera
    # 8 queries, offsets 10/5/0 fall on query steps: one render per query, none in between or at reset
    assert len(rendered) == 8, len(rendered)


def test_offsets_between_queries_are_rendered(env, task) -> None:
    pol = RecordingPolicy(history=(3, 0))
    res = run_episode(env, pol, task, 2, "recording")
    assert res.error is None
    stacks = [o["agentview_image"] for o in pol.seen]
    assert all(s.shape == (2, 32, 32, 3) for s in stacks)
    for k in range(1, len(stacks)):  # the t-3 frame is a real, distinct frame (not a query frame)
        assert not np.array_equal(stacks[k][0], stacks[k][1])
        assert not np.array_equal(stacks[k][0], stacks[k - 1][1])


def test_policy_exception_is_an_error_not_a_failure(env, task) -> None:
    pol = RecordingPolicy(history=(0,), fail_at=3)
    res = run_episode(env, pol, task, 0, "exploding")
    assert not res.success
    assert res.error is not None
    assert (res.error.type, res.error.where) == ("RuntimeError", "policy")
    assert "exploded on purpose" in res.error.message
    assert res.steps == task.settle_steps + 3 * 5
    # the env is still usable: the next episode runs normally
    ok = run_episode(env, RecordingPolicy(history=(0,)), task, 0, "recording")
    assert ok.error is None and ok.steps == task.settle_steps + 40


def test_bad_action_chunk_is_a_policy_error(env, task) -> None:
    class NaNPolicy(RecordingPolicy):
        def act(self, obs):
            return np.full((5, 7), np.nan)

    res = run_episode(env, NaNPolicy(history=(0,)), task, 0, "nan")
    assert res.error is not None and res.error.where == "policy" and "NaN" in res.error.message


def test_same_trial_same_outcome_whatever_ran_before(env, task) -> None:
    a = run_episode(env, RecordingPolicy(history=(0,)), task, 4, "recording")
    run_episode(env, RecordingPolicy(history=(0,)), task, 7, "recording")
    b = run_episode(env, RecordingPolicy(history=(0,)), task, 4, "recording")
    assert a.final_state_hash == b.final_state_hash and a.init_state_hash == b.init_state_hash
