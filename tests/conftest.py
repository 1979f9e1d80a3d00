"""Test-wide setup: headless rendering unless the user chose a backend (as the CLI does)."""

import os

# before anything imports mujoco: its GL backend is chosen at import time
os.environ.setdefault("MUJOCO_GL", "egl")
