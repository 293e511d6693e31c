import os

# headless rendering for the tests that draw the mechanism
os.environ.setdefault("MUJOCO_GL", "egl")
