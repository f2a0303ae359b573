#!/usr/bin/env bash
# Installs the Python package `platoon_join` (python/: the Rust environment as a Gymnasium
# environment, built with maturin) into the project venv, with its pinned dependencies
# (gymnasium, numpy, pytest, maturin; Stable-Baselines3 and Ray RLlib where PyTorch is). Sets up SUMO in
# the venv first when missing.
# Rebuilds the extension module every time (cargo makes that cheap when nothing changed).
set -euo pipefail

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$REPO_ROOT/.venv"
PY="$VENV/bin/python3"
MATURIN_VERSION="1.16.0"
# 1.2.2: the version Ray RLlib 2.61 pins, so both live in one venv.
GYMNASIUM_VERSION="1.2.2"

fail() {
    echo "setup-python: error: $*" >&2
    exit 1
}

[ -x "$PY" ] || bash "$REPO_ROOT/scripts/setup-sumo.sh"

version() {
    "$PY" -c "import importlib.metadata as m; print(m.version('$1'))" 2>/dev/null || true
}

if [ "$(version maturin)" != "$MATURIN_VERSION" ] || [ "$(version gymnasium)" != "$GYMNASIUM_VERSION" ] \
    || [ -z "$(version pytest)" ] || [ -z "$(version numpy)" ]; then
    echo "setup-python: installing maturin==$MATURIN_VERSION gymnasium==$GYMNASIUM_VERSION numpy pytest into $VENV"
    "$PY" -m pip install --disable-pip-version-check --quiet \
        "maturin==$MATURIN_VERSION" "gymnasium==$GYMNASIUM_VERSION" "numpy>=1.24,<3" "pytest>=8,<10" \
        || fail "pip install failed (network? see the pip output above)"
fi

# rliable, the reference the study's aggregates (interquartile mean, stratified bootstrap,
# probability of improvement) are tested against; pandas < 3 and arch 7.2, with which its
# bootstrap imports.
RLIABLE_VERSION="1.2.0"
if [ "$(version rliable)" != "$RLIABLE_VERSION" ] || [ "$(version arch)" != "7.2.0" ]; then
    echo "setup-python: installing rliable==$RLIABLE_VERSION arch==7.2.0 pandas<3 into $VENV"
    "$PY" -m pip install --disable-pip-version-check --quiet "rliable==$RLIABLE_VERSION" \
        "arch==7.2.0" "pandas>=2,<3" \
        || fail "pip install of rliable failed (network? see the pip output above)"
fi

# Stable-Baselines3 and Ray RLlib for the examples and their tests, when the venv has
# PyTorch (scripts/setup-torch.sh): pinned, and held to the torch and gymnasium there.
SB3_VERSION="2.9.2"
RAY_VERSION="2.61.0"
torch_version="$(version torch)"
if [ -n "$torch_version" ] && { [ "$(version stable_baselines3)" != "$SB3_VERSION" ] || [ "$(version ray)" != "$RAY_VERSION" ]; }; then
    echo "setup-python: installing stable-baselines3==$SB3_VERSION ray[rllib]==$RAY_VERSION (keeping torch $torch_version)"
    "$PY" -m pip install --disable-pip-version-check --quiet "stable-baselines3==$SB3_VERSION" \
        "ray[rllib]==$RAY_VERSION" "torch==$torch_version" "gymnasium==$GYMNASIUM_VERSION" \
        || fail "pip install of stable-baselines3 and ray[rllib] failed (network? see the pip output above)"
fi

echo "setup-python: building and installing platoon_join (maturin develop --release)"
# maturin develop installs into the virtualenv named by VIRTUAL_ENV.
(cd "$REPO_ROOT/python" && VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" \
    "$VENV/bin/maturin" develop --release --quiet) \
    || fail "maturin develop failed (see the cargo output above)"
"$PY" -c "import platoon_join; print('setup-python: ok: platoon_join', platoon_join.PlatoonJoinEnv.__name__)" \
    || fail "platoon_join does not import after the install"
