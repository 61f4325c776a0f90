"""gyf: Guardians as You Fall, safe falling for the Unitree Go1 in MuJoCo."""

import ctypes.util
import os

# Offscreen rendering must be chosen before mujoco is imported: EGL where the
# library exists (Mesa's software EGL works without a GPU), else OSMesa.
if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "osmesa"

__version__ = "0.1.0"
