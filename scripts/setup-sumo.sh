#!/usr/bin/env bash
# Installs SUMO for this project into a project-local, git-ignored venv (<repo>/.venv):
# PyPI eclipse-sumo (the sumo/netconvert binaries) and traci (the reference client), both
# pinned, and cantools (pinned), the independent DBC reader the CAN log tests compare with. Idempotent: when the pinned versions are already there it only checks them.
# The Rust code (sim-bridge::sumo) finds the binaries in this venv on its own.
set -euo pipefail

SUMO_VERSION="1.28.0"
CANTOOLS_VERSION="45.1.0"
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$REPO_ROOT/.venv"
PY="$VENV/bin/python3"

fail() {
    echo "setup-sumo: error: $*" >&2
    exit 1
}

installed_versions() {
    "$PY" - <<'PYEOF' 2>/dev/null
import importlib.metadata as m
print(m.version("eclipse-sumo"), m.version("traci"))
PYEOF
}

if [ ! -x "$PY" ]; then
    command -v python3 >/dev/null || fail "python3 not found; install Python 3 (with the venv module) first"
    echo "setup-sumo: creating venv $VENV"
    python3 -m venv "$VENV" || fail "'python3 -m venv $VENV' failed (on Debian/Ubuntu: apt-get install python3-venv)"
fi

if [ "$(installed_versions || true)" != "$SUMO_VERSION $SUMO_VERSION" ]; then
    echo "setup-sumo: installing eclipse-sumo==$SUMO_VERSION traci==$SUMO_VERSION into $VENV"
    "$PY" -m pip install --disable-pip-version-check --quiet \
        "eclipse-sumo==$SUMO_VERSION" "traci==$SUMO_VERSION" \
        || fail "pip install of eclipse-sumo==$SUMO_VERSION traci==$SUMO_VERSION failed (network? see the pip output above)"
fi

if [ "$("$PY" -c 'import importlib.metadata as m; print(m.version("cantools"))' 2>/dev/null || true)" != "$CANTOOLS_VERSION" ]; then
    echo "setup-sumo: installing cantools==$CANTOOLS_VERSION into $VENV"
    "$PY" -m pip install --disable-pip-version-check --quiet "cantools==$CANTOOLS_VERSION" \
        || fail "pip install of cantools==$CANTOOLS_VERSION failed (network? see the pip output above)"
fi

SUMO="$VENV/bin/sumo"
[ -x "$SUMO" ] || fail "$SUMO missing after install; remove $VENV and run this script again"
# Whole output first: piping into `head -n 1` can kill sumo with SIGPIPE, which pipefail
# then reports as a failure.
VERSION_OUTPUT="$("$SUMO" --version 2>&1)" || fail "'$SUMO --version' failed: $VERSION_OUTPUT"
VERSION_LINE="${VERSION_OUTPUT%%$'\n'*}"
case "$VERSION_LINE" in
    *" $SUMO_VERSION"*) ;;
    *) fail "expected SUMO $SUMO_VERSION, '$SUMO --version' says: $VERSION_LINE" ;;
esac
[ -x "$VENV/bin/netconvert" ] || fail "$VENV/bin/netconvert missing; remove $VENV and run this script again"

echo "setup-sumo: ok: $VERSION_LINE"
echo "setup-sumo: sumo       $SUMO"
echo "setup-sumo: netconvert $VENV/bin/netconvert"
echo "setup-sumo: cantools   $CANTOOLS_VERSION"
