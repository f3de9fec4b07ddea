#!/usr/bin/env bash
# entrain set-up: Debian packages, OpenFOAM v1912 headers, the IBM library, the
# Python environment. Idempotent: every step checks whether it has work to do.
# Run through `make setup`. Any failure names the step and what to do.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="$ROOT/build"
STAMPS="$BUILD/stamps"
mkdir -p "$STAMPS"

step=""
fail() {
    echo "entrain setup: FAILED at step '$step'. $1" >&2
    exit 1
}
trap 'fail "See the output above; fix the cause and run make setup again."' ERR
say() { printf '== %s\n' "$*"; }

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

# ---------------------------------------------------------------- 1. packages
step="Debian packages"
PACKAGES=(openfoam libopenfoam yade python3-yade liggghts libliggghts-dev libssl-dev
          flex g++ make openmpi-bin python3-venv bzip2)
PY="${PYTHON:-python3}"
# the random source's compiled loops (workflow/_placing.c) need the Python headers of the
# interpreter the environment is made from: Debian's come in python3-dev
if ! "$PY" -c 'import os, sys, sysconfig; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' 2>/dev/null; then
    PACKAGES+=(python3-dev)
fi
missing=()
for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" \
        || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    say "installing Debian packages: ${missing[*]}"
    command -v apt-get >/dev/null || fail "apt-get not found: entrain needs Debian 12 (bookworm)."
    $SUDO apt-get update -qq || fail "apt-get update failed: check the package sources."
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null \
        || fail "apt-get install ${missing[*]} failed."
else
    say "Debian packages: present"
fi

# ------------------------------------------------------- 2. OpenFOAM headers
step="OpenFOAM v1912 headers"
# An OpenFOAM that ships its sources (WM_PROJECT_DIR/src) is used as it is.
if [ -n "${WM_PROJECT_DIR:-}" ] && [ -d "${WM_PROJECT_DIR}/src/OpenFOAM" ]; then
    OF_SRC="$WM_PROJECT_DIR"
    say "OpenFOAM headers: using $OF_SRC"
else
    OF_SRC="$BUILD/openfoam-src/openfoam-OpenFOAM-v1912.200626"
    if [ ! -f "$STAMPS/openfoam-src" ]; then
        say "fetching the Debian source package of openfoam (headers)"
        mkdir -p "$BUILD/openfoam-src"
        if ! grep -rqs "deb-src" /etc/apt/sources.list /etc/apt/sources.list.d/ ; then
            echo "   adding a deb-src entry for bookworm main"
            $SUDO tee /etc/apt/sources.list.d/entrain-deb-src.sources >/dev/null <<'EOF'
Types: deb-src
URIs: http://deb.debian.org/debian
Suites: bookworm
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
            $SUDO apt-get update -qq || fail "apt-get update (deb-src) failed."
        fi
        tarball=$(ls "$BUILD"/openfoam-src/openfoam_1912.200626.orig.tar.bz2 2>/dev/null || true)
        if [ -z "$tarball" ]; then
            (cd "$BUILD/openfoam-src" && apt-get source --download-only openfoam 2>&1 | tail -1) \
                || fail "apt-get source --download-only openfoam failed: is a deb-src entry for bookworm configured?"
        fi
        echo "   unpacking headers"
        tar -C "$BUILD/openfoam-src" -xjf "$BUILD/openfoam-src/openfoam_1912.200626.orig.tar.bz2" \
            --wildcards 'openfoam-OpenFOAM-v1912.200626/wmake' 'openfoam-OpenFOAM-v1912.200626/etc' \
            'openfoam-OpenFOAM-v1912.200626/bin' 'openfoam-OpenFOAM-v1912.200626/META-INFO' \
            'openfoam-OpenFOAM-v1912.200626/src/OpenFOAM' 'openfoam-OpenFOAM-v1912.200626/src/OSspecific' \
            'openfoam-OpenFOAM-v1912.200626/src/finiteVolume' 'openfoam-OpenFOAM-v1912.200626/src/meshTools' \
            'openfoam-OpenFOAM-v1912.200626/src/Pstream' \
            || fail "unpacking the OpenFOAM source tarball failed (disk space?)."
        touch "$STAMPS/openfoam-src"
    else
        say "OpenFOAM headers: present in $OF_SRC"
    fi
fi

# ------------------------------------------------------------ 3. wmake tools
step="wmake environment"
set +u
export WM_MPLIB=SYSTEMOPENMPI WM_LABEL_SIZE=32 WM_PRECISION_OPTION=DP WM_COMPILE_OPTION=Opt
# Debian's OpenFOAM was built with exactly these options (debian/rules).
# shellcheck disable=SC1091
source "$OF_SRC/etc/bashrc" >/dev/null 2>&1 || true
set -u
[ -n "${WM_PROJECT_DIR:-}" ] && [ -n "${WM_OPTIONS:-}" ] \
    || fail "sourcing $OF_SRC/etc/bashrc did not set the wmake variables."
if [ "$OF_SRC" = "$BUILD/openfoam-src/openfoam-OpenFOAM-v1912.200626" ]; then
    if [ ! -f "$STAMPS/wmake-tools" ]; then
        say "building wmake helper tools"
        step="wmake helper tools"
        (cd "$WM_PROJECT_DIR/wmake/src" && ./Allmake >/dev/null) \
            || fail "wmake/src/Allmake failed (is flex installed?)."
        step="lnInclude"
        for lib in OpenFOAM OSspecific/POSIX finiteVolume meshTools; do
            wmakeLnInclude -u "$WM_PROJECT_DIR/src/$lib" >/dev/null
        done
        touch "$STAMPS/wmake-tools"
    fi
fi

# ----------------------------------------------------------- 4. IBM library
step="IBM library (wmake libso)"
export ENTRAIN_LIBBIN="$BUILD/lib"
mkdir -p "$ENTRAIN_LIBBIN"
say "building libentrainIBM.so (log: build/wmake.log)"
if ! (cd "$ROOT/openfoam_case/src/entrainIBM" && wmake libso) > "$BUILD/wmake.log" 2>&1; then
    grep -E "error|Error" "$BUILD/wmake.log" | head -20 >&2 || true
    fail "wmake libso in openfoam_case/src/entrainIBM failed: see build/wmake.log."
fi
[ -f "$ENTRAIN_LIBBIN/libentrainIBM.so" ] || fail "wmake ran but build/lib/libentrainIBM.so is missing."

step="C++ unit tests (build)"
make -s -C "$ROOT/openfoam_case/src/entrainIBM/tests" BIN="$BUILD/bin" \
    || fail "building the C++ unit tests failed."

# -------------------------------------------------------- 5. Python package
step="Python environment"
if [ ! -x "$ROOT/.venv/bin/python" ]; then
    say "creating .venv with $PY"
    "$PY" -m venv "$ROOT/.venv" || fail "$PY -m venv failed (install python3-venv)."
fi
want=$(cat "$ROOT/pyproject.toml" "$ROOT/setup.py" "$ROOT/workflow/_placing.c" | sha256sum | cut -c1-16)
if [ "$(cat "$STAMPS/venv" 2>/dev/null)" != "$want" ] \
        || ! "$ROOT/.venv/bin/python" -c "import workflow._placing" 2>/dev/null; then
    say "installing entrain and its test extras into .venv"
    if ! { "$ROOT/.venv/bin/python" -m pip install -q --upgrade pip \
           && "$ROOT/.venv/bin/python" -m pip install -q -e "$ROOT[test]"; } > "$BUILD/pip.log" 2>&1; then
        tail -20 "$BUILD/pip.log" >&2
        fail "pip install -e .[test] failed: see build/pip.log."
    fi
    echo "$want" > "$STAMPS/venv"
else
    say "Python environment: up to date"
fi

say "setup complete: library $ENTRAIN_LIBBIN/libentrainIBM.so, environment .venv"
