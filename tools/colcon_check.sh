#!/usr/bin/env bash
# Prove the ROS-install path: `colcon build` the package in a scratch workspace and
# check what `ros2 run sh60_rotor <exe>` would need (executables in lib/<pkg>/, the
# ament index marker, share/<pkg>/package.xml).
#
# Env: COLCON_VENV (default .venv-colcon, reused while newer than the requirement
# files), PYTHON (default python3), KEEP_WS=1 to keep the scratch workspace,
# COLCON_ARGS for extra `colcon build` arguments (e.g. --merge-install, --symlink-install).
set -euo pipefail

PKG=sh60_rotor
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${COLCON_VENV:-$ROOT/.venv-colcon}"
PYTHON="${PYTHON:-python3}"

fail() { echo "colcon-check: FAIL: $*"; exit 1; }

# 1. Tool venv: runtime wheels + colcon + ament_package + setuptools<80.
stamp="$VENV/.stamp"
if [[ ! -f "$stamp" || "$ROOT/requirements.txt" -nt "$stamp" || "$ROOT/requirements-colcon.txt" -nt "$stamp" ]]; then
    echo "colcon-check: preparing $VENV"
    [[ -x "$VENV/bin/python" ]] || "$PYTHON" -m venv "$VENV"
    "$VENV/bin/pip" install -q -r "$ROOT/requirements.txt" -r "$ROOT/requirements-colcon.txt"
    touch "$stamp"
fi
export VIRTUAL_ENV="$VENV"
export PATH="$VENV/bin:$PATH"
# The ament index of the ROS wheels lives in the venv prefix (PLATFORM-NOTES).
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"

# 2. Scratch workspace with a copy of the package's files (tracked or not ignored;
#    deleted-but-tracked files skipped).
WS="$(mktemp -d "${TMPDIR:-/tmp}/sh60_colcon.XXXXXX")"
if [[ "${KEEP_WS:-0}" == 1 ]]; then echo "colcon-check: workspace kept at $WS"
else trap 'rm -rf "$WS"' EXIT; fi
mkdir -p "$WS/src/$PKG"
(cd "$ROOT" && git ls-files -z --cached --others --exclude-standard \
    | while IFS= read -r -d '' f; do if [[ -f "$f" ]]; then printf '%s\0' "$f"; fi; done \
    | tar --null -T - -cf -) | tar -xf - -C "$WS/src/$PKG"

# 3. Build.
cd "$WS"
if ! colcon build --base-paths src ${COLCON_ARGS:-} --event-handlers console_direct- > "$WS/build.log" 2>&1; then
    tail -n 40 "$WS/build.log"
    fail "colcon build failed"
fi
# Show build warnings, minus two known-harmless ones (the venv prefix has no
# local_setup.* files; colcon disables byte-compiling).
grep -i 'warning' "$WS/build.log" | grep -vE "doesn't contain any 'local_setup|byte-compiling is disabled" \
    | sort -u | sed 's/^/colcon-check: build /' || true

# colcon-ros silently installs a missing marker / package.xml itself ("fallback will be
# removed"): on a real ROS install setup.py must do it, so treat that as a failure.
if grep -q "doesn't explicitly install" "$WS/build.log"; then
    fail "setup.py data_files do not install the ament marker or package.xml (colcon fallback used)"
fi

# 4. Install layout: isolated (install/<pkg>/...) is colcon's default, merged with --merge-install.
layout="$(cat install/.colcon_install_layout 2>/dev/null || echo isolated)"
case "$layout" in
    isolated) PREFIX="$WS/install/$PKG" ;;
    merged)   PREFIX="$WS/install" ;;
    *)        fail "unknown colcon install layout '$layout'" ;;
esac
echo "colcon-check: layout=$layout prefix=${PREFIX#"$WS"/}"

# 5. Checks. Console scripts are read from setup.py (setuptools.setup intercepted).
mapfile -t scripts < <(cd "src/$PKG" && python - <<'EOF'
import setuptools
captured = {}
setuptools.setup = lambda **kw: captured.update(kw)
exec(compile(open('setup.py').read(), 'setup.py', 'exec'), {'__name__': '__main__'})
for spec in captured.get('entry_points', {}).get('console_scripts', []):
    print(spec.split('=')[0].strip())
EOF
)
(( ${#scripts[@]} > 0 )) || fail "no console_scripts found in setup.py"

missing=()
for exe in "${scripts[@]}"; do
    [[ -x "$PREFIX/lib/$PKG/$exe" ]] || missing+=("lib/$PKG/$exe")
done
[[ -f "$PREFIX/share/ament_index/resource_index/packages/$PKG" ]] \
    || missing+=("share/ament_index/resource_index/packages/$PKG")
[[ -f "$PREFIX/share/$PKG/package.xml" ]] || missing+=("share/$PKG/package.xml")
# Launch files: every launch/*.launch.{py,xml} of the package, where `ros2 launch
# sh60_rotor <file>` looks (share/<pkg>/launch, installed by setup.py's data_files).
launch_files=()
for f in "src/$PKG"/launch/*.launch.py "src/$PKG"/launch/*.launch.xml; do
    [[ -f "$f" ]] && launch_files+=("$(basename "$f")")
done
(( ${#launch_files[@]} > 0 )) || fail "no launch/*.launch.py or *.launch.xml in the package"
for f in "${launch_files[@]}"; do
    [[ -f "$PREFIX/share/$PKG/launch/$f" ]] || missing+=("share/$PKG/launch/$f")
done
(( ${#missing[@]} == 0 )) || fail "missing under ${PREFIX#"$WS"/}: ${missing[*]}"

# 6. After sourcing the workspace: the packages import from the install prefix, and
#    the executables are found the way `ros2 run` looks them up.
set +u; source "$WS/install/local_setup.bash"; set -u
found="$(cd / && python -c "
import os, rotor_sim, rotor_hums
from ament_index_python.packages import get_package_prefix
prefix = get_package_prefix('$PKG')
for m in (rotor_sim, rotor_hums):  # from the workspace (build/ with --symlink-install)
    assert m.__file__.startswith('$WS/'), f'{m.__name__} imported from {m.__file__}'
print(' '.join(sorted(os.listdir(os.path.join(prefix, 'lib', '$PKG')))))")" \
    || fail "ament index lookup of $PKG, or import from the install prefix, failed"
for exe in "${scripts[@]}"; do
    [[ " $found " == *" $exe "* ]] || fail "ament lookup does not find $exe (found: $found)"
done
# ... and the launch files the way `ros2 launch` finds them (ament share directory); the
# installed Python one compiles, the XML one parses (launch itself is not installable here).
(cd / && python -c "
import os, sys, xml.etree.ElementTree as ET
from ament_index_python.packages import get_package_share_directory
d = os.path.join(get_package_share_directory('$PKG'), 'launch')
for f in sys.argv[1:]:
    p = os.path.join(d, f)
    src = open(p).read()
    if f.endswith('.py'):
        compile(src, p, 'exec')
    else:
        ET.fromstring(src)
" "${launch_files[@]}") || fail "installed launch files not found through the ament index, or broken"

# 7. An installed executable runs and finds its installed config (share/sh60_rotor/config).
(cd / && SH60_ROTOR_CONFIG= "$PREFIX/lib/$PKG/rotor_fanplot" --out "$WS/fanplot" >/dev/null) \
    || fail "installed rotor_fanplot did not run from the install prefix"
[[ -f "$WS/fanplot/fanplot.csv" ]] || fail "installed rotor_fanplot wrote no fanplot.csv"

# 8. The installed node runs as `ros2 run sh60_rotor rotor_sim_node` would start it, on a
#    private domain, with an installed example params file, and stops cleanly on Ctrl-C
#    (job control on: a script's background jobs would otherwise ignore SIGINT).
params="$PREFIX/share/$PKG/config/fault_track_split.yaml"
[[ -f "$params" ]] || fail "installed config lacks fault_track_split.yaml"
log="$WS/rotor_sim_node.log"
set -m
ROS_DOMAIN_ID=$(python -c "import domain_coordinator as d; c = d.domain_id(); print(c.__enter__())") \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "$PREFIX/lib/$PKG/rotor_sim_node" \
    --ros-args --params-file "$params" >"$log" 2>&1 &
node_pid=$!
set +m
sleep 8
kill -INT "$node_pid" 2>/dev/null || fail "installed rotor_sim_node exited early: $(tail -3 "$log")"
wait "$node_pid" || fail "installed rotor_sim_node did not stop cleanly on SIGINT: $(tail -3 "$log")"

# 9. The README's user commands from the install space, as a user meets them: a clean
#    environment (only HOME, a system PATH and the underlay's AMENT_PREFIX_PATH -- the venv
#    holding the ROS wheels, what /opt/ros/jazzy/setup.bash is on a ROS install), then
#    `source install/setup.bash`, from a directory outside the checkout and the workspace.
#    `ros2 run` is not installed here: each command runs the console script from
#    lib/sh60_rotor, where `ros2 run sh60_rotor <exe>` finds it.
outside="$(mktemp -d "${TMPDIR:-/tmp}/sh60_user.XXXXXX")"
trap 'rm -rf "$outside"; [[ "${KEEP_WS:-0}" == 1 ]] || rm -rf "$WS"' EXIT
user_cmd() {   # user_cmd <label> <command...>: run in the clean shell, log to $outside/<label>.log
    local label="$1"; shift
    env -i HOME="$HOME" PATH=/usr/local/bin:/usr/bin:/bin AMENT_PREFIX_PATH="$VENV" \
        OPENBLAS_NUM_THREADS=1 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
        ROS_DOMAIN_ID="${USER_DOMAIN:-0}" bash -c '
        set -e; source "$1/install/setup.bash"; cd "$2"; shift 2; exec "$@"' \
        _ "$WS" "$outside" "$@" >"$outside/$label.log" 2>&1
}
user_run() {   # as user_cmd; a non-zero exit fails the check
    local label="$1"
    user_cmd "$@" || { tail -n 15 "$outside/$label.log"; shift
                       fail "user command failed from the install space: $*"; }
}
lib="$PREFIX/lib/$PKG"
share="$PREFIX/share/$PKG"
USER_DOMAIN=$(python -c "import domain_coordinator as d; c = d.domain_id(); print(c.__enter__())")
# rotor_trim: the trimmed baseline (README "Other tools")
user_run trim "$lib/rotor_trim"
# rotor_evaluate, no argument: the reference bags installed under share/sh60_rotor/bags,
# found through the ament index (the README's CI command)
[[ -f "$share/bags/torsion_crack/metadata.yaml" ]] || fail "reference bags not installed under share/$PKG/bags"
user_run evaluate "$lib/rotor_evaluate" -q
# rotor_replay on an installed bag (the README's `bags/torsion_crack`, from share/)
user_run replay "$lib/rotor_replay" "$share/bags/torsion_crack" --rate 50
# rotor_rtb demo, short: its three nodes found through the ament index (lib/sh60_rotor)
# (exit 1 when one flight does not bring it within limits: the loop ran, which is the check)
user_cmd rtb_demo "$lib/rotor_rtb" demo --regimes hover --revolutions 4 --flights 1 \
    --timeout 900 || true
grep -q "before / after (measured)" "$outside/rtb_demo.log" \
    || { tail -n 15 "$outside/rtb_demo.log"; fail "rotor_rtb demo did not run its closed loop from the install space"; }

echo "colcon-check: PASS ($layout layout; executables: ${scripts[*]}; launch: ${launch_files[*]}; user commands: rotor_trim, rotor_evaluate, rotor_replay, rotor_rtb demo)"
