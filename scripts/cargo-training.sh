#!/usr/bin/env bash
# Runs cargo with what the `training` feature (tch on the venv's PyTorch) needs: the venv's
# python first on PATH and LIBTORCH_USE_PYTORCH=1, so torch-sys links the installed
# libtorch (its lib/ folder goes into the binaries' rpath, see train/build.rs). Binaries
# land in target/training/ (e.g. target/training/release/train).
# Usage: bash scripts/cargo-training.sh test -p train --features training
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$REPO_ROOT/scripts/setup-torch.sh" >/dev/null
export PATH="$REPO_ROOT/.venv/bin:$PATH"
export LIBTORCH_USE_PYTORCH=1
# Its own target folder: the feature build and the default one (run.sh, test.sh) would
# otherwise overwrite each other's binaries and rebuild each other's crates.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$REPO_ROOT/target/training}"
exec cargo "$@"
