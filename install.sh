#!/usr/bin/env bash
# Install mosaic into ./.venv with everything its tests need, at the exact versions of constraints.txt
# (CPU PyTorch 2.13.0; pyproject.toml only declares ranges).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -c constraints.txt "torch==2.13.0"
.venv/bin/python -m pip install -q -c constraints.txt -e ".[dev,ray]"
# The default raw-layout audio encoder's weights: aisfx's own pins (numpy==1.23, librosa==0.9.2) cannot be met
# beside mosaic, and mosaic reads only its checkpoint file, so it comes without its requirements.
.venv/bin/python -m pip install -q --no-deps -r requirements-nodeps.txt
.venv/bin/python -c "import torch, ray, mosaic; print('mosaic', mosaic.__version__, 'torch', torch.__version__, 'ray', ray.__version__)"
