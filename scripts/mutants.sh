#!/usr/bin/env bash
# Mutation testing with cargo-mutants: does the test suite fail when the code is wrong?
#
#   bash scripts/mutants.sh controller           # every mutant of the controller crate
#   bash scripts/mutants.sh files FILE...        # the mutants of these files (their crate's tests)
#   bash scripts/mutants.sh diff [BASE]          # controller mutants in the lines changed
#                                                # since BASE (default: .ci/mutants-base,
#                                                # the revision the last landed work ended
#                                                # at; the test script runs this)
#
# Equivalent mutants (that no test can catch because they change nothing) are listed with
# their reasons in .cargo/mutants.toml. Results land in out/mutants/ (missed.txt,
# caught.txt, ...; out/mutants-diff/ for `diff`). sim-bridge and train mutants run SUMO
# tests: scripts/setup-sumo.sh first. Installs cargo-mutants if missing.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo-mutants >/dev/null 2>&1; then
  cargo install --locked cargo-mutants@27.1.0
fi
if [ -x .venv/bin/python3 ]; then
  export PATH="$PWD/.venv/bin:$PATH"
fi

jobs=${MUTANTS_JOBS:-2}
mode=${1:-controller}
shift || true
case "$mode" in
  controller)
    cargo mutants -p controller -j "$jobs" --output out/mutants "$@"
    ;;
  files)
    args=()
    for f in "$@"; do args+=(--file "$f"); done
    cargo mutants -j "$jobs" --output out/mutants "${args[@]}"
    ;;
  diff)
    base=${1:-$(cat .ci/mutants-base 2>/dev/null || echo HEAD~1)}
    mkdir -p out
    git diff "$base" -- controller > out/mutants.diff
    if [ ! -s out/mutants.diff ]; then
      echo "no controller change since $base: no mutants to test"
      exit 0
    fi
    cargo mutants -p controller -j "$jobs" --output out/mutants-diff --in-diff out/mutants.diff
    ;;
  *)
    echo "usage: $0 controller | files FILE... | diff [BASE]" >&2
    exit 2
    ;;
esac
