# Sourced by scripts/demo.sh and scripts/test.sh: create .venv if missing and install the
# project (with its test extras) into it.  Safe to rerun: reinstalls only when
# pyproject.toml changed since the last successful install.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  echo "[rotor_twin] creating $VENV" >&2
  "$PY" -m venv "$VENV"
fi
STAMP="$VENV/.rotor_twin_installed"
if [ ! -f "$STAMP" ] || [ "$ROOT/pyproject.toml" -nt "$STAMP" ] || ! "$VENV/bin/python" -c "import rotor_twin, rclpy" 2>/dev/null; then
  echo "[rotor_twin] installing dependencies into $VENV (first run: ~1.5 GB, a minute or two)" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip >&2
  "$VENV/bin/python" -m pip install -q -e "$ROOT[test]" >&2
  touch "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
# Safe defaults: DDS discovery stays on this machine unless the caller opted out.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$VENV/numba_cache}"
# One-time precompile of the simulator into that cache, with a progress line: a fresh clone's
# first demo or test run compiles here, once and visibly, not silently inside the first twin.
# Skipped while the warm-up stamp is newer than every physics source (numba's cache is current).
WARM_STAMP="$NUMBA_CACHE_DIR/rotor_twin_warmup.json"
if [ ! -f "$WARM_STAMP" ] || [ -n "$(find "$ROOT/rotor_twin/physics" -name '*.py' -newer "$WARM_STAMP" | head -n 1)" ]; then
  "$VENV/bin/python" -c 'import sys
from rotor_twin.physics import warmup
s = warmup(lambda line: print(line, file=sys.stderr, flush=True))
print(f"[rotor_twin] simulator ready ({s:.0f} s)", file=sys.stderr)' >&2
fi
cd "$ROOT"
