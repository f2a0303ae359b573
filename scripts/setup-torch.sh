#!/usr/bin/env bash
# Installs PyTorch 2.13.0 (the libtorch that tch 0.26 builds against) into the project venv
# next to SUMO, for the `training` feature of the train crate. Idempotent: when the pinned
# version is there it only checks it. About 4.7 GB (the PyPI wheel carries CUDA libraries,
# needed even on CPU).
set -euo pipefail

TORCH_VERSION="2.13.0"
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$REPO_ROOT/.venv"
PY="$VENV/bin/python3"

fail() {
    echo "setup-torch: error: $*" >&2
    exit 1
}

[ -x "$PY" ] || bash "$REPO_ROOT/scripts/setup-sumo.sh"

installed() {
    "$PY" - <<'PYEOF' 2>/dev/null
import importlib.metadata as m
print(m.version("torch").split("+")[0])
PYEOF
}

if [ "$(installed || true)" != "$TORCH_VERSION" ]; then
    echo "setup-torch: installing torch==$TORCH_VERSION into $VENV (large download)"
    "$PY" -m pip install --disable-pip-version-check --quiet "torch==$TORCH_VERSION" \
        || fail "pip install torch==$TORCH_VERSION failed (network or disk space? see the pip output above)"
fi
[ "$(installed || true)" = "$TORCH_VERSION" ] || fail "torch $TORCH_VERSION missing after install; remove $VENV and run again"
echo "setup-torch: ok: torch $TORCH_VERSION in $VENV"
