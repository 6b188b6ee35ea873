"""DeepMind Control pixel environments: action repeat, frame stack, camera, rendering, seeding."""

import os

# Headless rendering unless the user chose a backend; must happen before mujoco is imported, so here,
# before any module of this package (dmc, check_tasks) imports it.
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "egl":
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
