#!/usr/bin/env bash
# The wheels scripts/gpu_run.sh installs on a GPU machine without internet, which brings PyTorch, JAX
# (with CUDA), numpy and scipy itself: gyf's other run-time packages, in .gpu-wheels/ (about 40 MB,
# within what travels to the device). Warp (warp-lang, 150 MB) is too large to travel: mjx-warp runs
# there only where Warp is installed.
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/python -m pip download -q --no-deps -d .gpu-wheels \
  mujoco==4.0.1 mujoco-core==4.0.1 mujoco-studio==4.0.1 mujoco-mjx==3.17.0 glfw pyopengl etils trimesh \
  rsl-rl-lib==5.5.1 tensordict cloudpickle pyvers tyro docstring-parser typeguard typing-extensions \
  rich markdown-it-py mdurl pygments array-api-compat tensorboard tensorboard-data-server markdown werkzeug \
  absl-py protobuf gitpython gitdb smmap
du -sh .gpu-wheels
