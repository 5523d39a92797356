"""The official LIBERO / LIBERO-PRO benchmark's side of the pipe: a program for its own interpreter.

:class:`gdbench.official.client.OfficialLiberoEnv` starts this package with the benchmark's Python
(``.venv-libero``), by path (``python -u gdbench/official/worker``: see ``__main__``), and drives it
over a pipe (:mod:`gdbench.official.wire`). It imports only the standard library, numpy, MuJoCo and
the benchmark with its robosuite 1.4; nothing here imports gdbench, and nothing in gdbench imports
it (an import-linter contract).

* ``loop``: the pipe loop, one task's scene at a time plus the benchmark-wide queries;
* ``benchmark``: the installed benchmark's facts (suites, init states, versions);
* ``scene``: :class:`LiberoScene`, one task's env run the way openpi's LIBERO client runs it;
* ``replay``: openpi's generator before each trial's reset, reproduced in any order;
* ``robosuite14``: what is patched into robosuite 1.4's env to render only read frames and to
  reset from a model compiled once;
* ``scene_facts``: the scene's geometry and poses a privileged policy reads;
* ``layout``: gdbench's ``object_shift`` perturbation, moving a restored scene's objects.

The episode protocol is openpi's LIBERO client's (``examples/libero/main.py``): one env per task
built with ``OffScreenRenderEnv``, ``env.seed(seed)`` once, then per episode ``env.reset()`` and
``env.set_init_state(init_states[trial])``. Camera observables keep robosuite's sampling schedule,
but each camera's sensor renders only during the steps whose frame will be read (``arm``) and
returns a placeholder otherwise, so the frames a policy reads are the pixels an always-rendering
env would give, at a fraction of the cost (rendering the textured scenes dominates a step). Each
reset is robosuite's hard reset, but from a copy of the task's model compiled once per worker
instead of a new compile of the same XML.
"""
