#!/usr/bin/env bash
# Regenerates docs/figures/gui-join.png: a join in progress as sumo-gui draws it (the
# joiner red, its target yellow, the landing neighbours white, the next platoon's leader
# purple), taken with TraCI's screenshot command on a virtual X display (Xvfb), from
# `train eval --gui`: the rule-based policy, load pair (1000, 1000), seed 1, 9 s after the
# first joiner was chosen, when it has fallen back behind its target. Usage:
#
#   bash scripts/gui-screenshot.sh [OUT.png]
#
# Installs what it needs, as root: SUMO into the venv (scripts/setup-sumo.sh), and the
# Debian packages for Xvfb (xvfb, xauth), for its software OpenGL (libgl1-mesa-dri) and
# for any shared library sumo-gui lacks (ldd).
set -euo pipefail
cd "$(dirname "$0")/.."

OUT="${1:-docs/figures/gui-join.png}"
AFTER_S=9

fail() {
    echo "gui-screenshot: error: $*" >&2
    exit 1
}

bash scripts/setup-sumo.sh >/dev/null

if [ -n "${SUMO_GUI_BINARY:-}" ]; then
    SUMO_GUI="$SUMO_GUI_BINARY"
else
    SUMO_GUI="$(ls .venv/lib/python3*/site-packages/sumo/bin/sumo-gui 2>/dev/null | head -n 1)"
fi
[ -x "$SUMO_GUI" ] || fail "no sumo-gui (looked for ${SUMO_GUI:-.venv/lib/python3*/site-packages/sumo/bin/sumo-gui}; set SUMO_GUI_BINARY)"

# The Debian package of each system library sumo-gui may link (the wheel brings the rest).
package_of() {
    case "$1" in
        libGL.so.1) echo libgl1 ;;
        libGLX.so.0) echo libglx0 ;;
        libGLdispatch.so.0) echo libglvnd0 ;;
        libGLU.so.1) echo libglu1-mesa ;;
        libX11.so.6) echo libx11-6 ;;
        libXext.so.6) echo libxext6 ;;
        libXrender.so.1) echo libxrender1 ;;
        libXcursor.so.1) echo libxcursor1 ;;
        libXft.so.2) echo libxft2 ;;
        libXinerama.so.1) echo libxinerama1 ;;
        libXrandr.so.2) echo libxrandr2 ;;
        libXfixes.so.3) echo libxfixes3 ;;
        libxcb.so.1) echo libxcb1 ;;
        libXau.so.6) echo libxau6 ;;
        libXdmcp.so.6) echo libxdmcp6 ;;
        libfontconfig.so.1) echo libfontconfig1 ;;
        libfreetype.so.6) echo libfreetype6 ;;
        libexpat.so.1) echo libexpat1 ;;
        libz.so.1) echo zlib1g ;;
        libatomic.so.1) echo libatomic1 ;;
        libstdc++.so.6) echo libstdc++6 ;;
        libgcc_s.so.1) echo libgcc-s1 ;;
        *) return 1 ;;
    esac
}

packages=()
command -v xvfb-run >/dev/null || packages+=(xvfb)
command -v xauth >/dev/null || packages+=(xauth)
[ -e /usr/lib/x86_64-linux-gnu/dri/swrast_dri.so ] || packages+=(libgl1-mesa-dri)
for lib in $(ldd "$SUMO_GUI" | awk '/not found/ { print $1 }'); do
    package="$(package_of "$lib")" || fail "sumo-gui needs $lib, and this script does not know its Debian package"
    packages+=("$package")
done
if [ ${#packages[@]} -gt 0 ]; then
    [ "$(id -u)" = 0 ] || fail "needs root to install ${packages[*]} (or install them first)"
    echo "gui-screenshot: installing ${packages[*]}"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${packages[@]}") >/dev/null \
        || fail "apt-get install ${packages[*]} failed"
fi
missing="$(ldd "$SUMO_GUI" | awk '/not found/ { print $1 }')"
[ -z "$missing" ] || fail "sumo-gui still lacks: $missing"

cargo build --release --locked -p train -j "${CARGO_BUILD_JOBS:-2}"

# The evaluation's own outputs stay in target/, for a look when the picture is missing.
work=target/gui-screenshot
rm -rf "$work"
mkdir -p "$work"
xvfb-run -a -s "-screen 0 1280x1024x24" target/release/train eval \
    --policy scripted --loads 1000,1000 --events 1 --seed 1 \
    --gui --gui-delay-ms 0 --gui-screenshot "$work/gui-join.png" --gui-screenshot-after "$AFTER_S" \
    --out "$work/eval" >/dev/null
[ -s "$work/gui-join.png" ] || fail "sumo-gui wrote no screenshot (did the first join end within ${AFTER_S} s? see $work/eval/events.csv)"
mkdir -p "$(dirname "$OUT")"
mv "$work/gui-join.png" "$OUT"
echo "gui-screenshot: wrote $OUT ($(wc -c <"$OUT") bytes)"
