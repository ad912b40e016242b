"""vsenvs: MuJoCo visual-servoing environments for Gymnasium.

``import vsenvs`` registers every environment ID declared in :mod:`vsenvs.catalog` (listed in
:data:`ENV_IDS`). Entry points are strings, so importing the package loads no simulator until
an environment is made.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    # Headless by default: EGL on Mesa's software rasteriser when no GPU or display exists.
    os.environ.setdefault("MUJOCO_GL", "egl")

from gymnasium.envs.registration import register

__version__ = "0.1.0"

from vsenvs.catalog import DECLARATIONS

#: Every registered ID, in the order of :data:`vsenvs.catalog.DECLARATIONS`.
ENV_IDS: list[str] = []
for _declaration in DECLARATIONS.values():
    register(
        id=_declaration.id,
        entry_point=_declaration.entry_point,
        max_episode_steps=_declaration.max_episode_steps,
        kwargs=dict(_declaration.kwargs),
        vector_entry_point=_declaration.vector_entry_point,
    )
    ENV_IDS.append(_declaration.id)
