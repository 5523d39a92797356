"""Everything that touches robosuite/MuJoCo: objects, fixtures, scenes, predicates, the env.

Importing this package selects the headless GL backend (environment variables only) before
MuJoCo is imported, and quiets robosuite's import-time chatter (its private-macro warnings and
per-reset controller INFO lines); robosuite errors still show.
"""

import logging

from gdbench.sim.gl import select_backend

select_backend()
logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= logging.ERROR)
