# Sourced by the scripts beside it: create or reuse the project's venv, install
# the locked dependencies into it when the lock changes, and set what the ROS 2
# wheels do not. Variables (all optional):
#   QUAD_MRP_VENV   where the venv lives (default: <repo>/.venv)
#   PYTHON          the interpreter that creates it (default: python3)
# A stamp in the venv holds the lock's hash and the interpreter's version: a
# second run compares it and installs nothing.

QUAD_MRP_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
QUAD_MRP_VENV="${QUAD_MRP_VENV:-$QUAD_MRP_ROOT/.venv}"
QUAD_MRP_LOCK="$QUAD_MRP_ROOT/requirements.lock"

_qm_say() { printf 'quad_mrp_control: %s\n' "$*" >&2; }

_qm_stamp() {
    # the lock's content and the interpreter that the venv was made with
    local py="${1}"
    { sha256sum "$QUAD_MRP_LOCK" | cut -d' ' -f1
      "$py" -c 'import sys; print(sys.version)'; } | sha256sum | cut -d' ' -f1
}

_qm_install() {
    local base_py="${PYTHON:-python3}"
    if ! command -v "$base_py" >/dev/null 2>&1; then
        _qm_say "no $base_py on PATH: install Python 3.11 (python3, python3-venv) or set PYTHON"
        return 1
    fi
    if [ ! -x "$QUAD_MRP_VENV/bin/python" ]; then
        _qm_say "creating the venv $QUAD_MRP_VENV"
        "$base_py" -m venv "$QUAD_MRP_VENV" || return 1
    fi
    local want have=""
    want="$(_qm_stamp "$QUAD_MRP_VENV/bin/python")" || return 1
    [ -f "$QUAD_MRP_VENV/.lock-stamp" ] && have="$(cat "$QUAD_MRP_VENV/.lock-stamp")"
    if [ "$want" != "$have" ]; then
        if [ -n "$have" ]; then
            # the lock changed: a fresh venv, so that nothing it no longer lists stays behind
            _qm_say "requirements.lock changed: rebuilding $QUAD_MRP_VENV"
            rm -rf "$QUAD_MRP_VENV"
            "$base_py" -m venv "$QUAD_MRP_VENV" || return 1
        fi
        _qm_say "installing requirements.lock into $QUAD_MRP_VENV (about a minute, once)"
        # pip warns once per package about local index folders that do not hold it: drop those
        # lines; pip's own exit status is kept
        local log rc
        log="$(mktemp)"
        "$QUAD_MRP_VENV/bin/python" -m pip install --disable-pip-version-check --progress-bar off -q \
            -r "$QUAD_MRP_LOCK" >"$log" 2>&1
        rc=$?
        grep -v "^WARNING: Location '" "$log" >&2 || true
        rm -f "$log"
        if [ "$rc" -ne 0 ]; then
            _qm_say "pip install -r requirements.lock failed (exit $rc)"
            return "$rc"
        fi
        echo "$want" >"$QUAD_MRP_VENV/.lock-stamp"
    fi
}

_qm_setup() {
    mkdir -p "$(dirname "$QUAD_MRP_VENV")"
    if command -v flock >/dev/null 2>&1; then
        # two scripts started at once on a fresh clone install once
        (
            flock 9
            _qm_install
        ) 9>"$QUAD_MRP_VENV.lock" || return 1
    else
        _qm_install || return 1
    fi
    # What the ROS wheels do not set: their ament prefix (message definitions and
    # package index, read by the recorder and the node executables), and, unless
    # the shell chose one, discovery on this host only (see the README, "Discovery").
    case ":${AMENT_PREFIX_PATH:-}:" in
        *":$QUAD_MRP_VENV:"*) ;;
        *) export AMENT_PREFIX_PATH="$QUAD_MRP_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
    esac
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
    export PATH="$QUAD_MRP_VENV/bin:$PATH"
    export VIRTUAL_ENV="$QUAD_MRP_VENV"
    export PYTHONPATH="$QUAD_MRP_ROOT${PYTHONPATH:+:$PYTHONPATH}"
}

_qm_setup || { _qm_say "set-up failed"; exit 1; }
