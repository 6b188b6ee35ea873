#!/usr/bin/env bash
# What `make install` and `make train` need from the system before pip runs: Python >= 3.10 with venv
# (Debian's python3 has no venv or pip without python3-venv), g++ (torch.compile on a CPU) and the headless EGL/OpenGL libraries
# MuJoCo renders with (libglvnd + Mesa's software renderer). Prints what is missing and the one apt
# line that installs it, and exits 2; silent and 0 when all is there.
# Settings: PYTHON (python3), LDCONFIG (ldconfig: the library cache to read), SHIFTNORM_SKIP_PREREQS=1
# skips the check (a distribution other than Debian/Ubuntu, a module system on a cluster).
set -uo pipefail
[ "${SHIFTNORM_SKIP_PREREQS:-0}" = 1 ] && exit 0
PY=${PYTHON:-python3}
LDCONFIG=${LDCONFIG:-$(command -v ldconfig || echo /sbin/ldconfig)}
APT_LINE="sudo apt-get install -y python3 python3-venv python3-dev libegl1 libgl1-mesa-dri libopengl0 g++ make git"
missing=()

if ! command -v "$PY" >/dev/null 2>&1; then
    missing+=("$PY (Python >= 3.10)")
elif ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
    missing+=("Python >= 3.10 ($PY is $("$PY" -c 'import platform; print(platform.python_version())'))")
elif ! "$PY" -c 'import ensurepip, venv' 2>/dev/null; then
    missing+=("Python's venv with pip (python3-venv)")
fi
# torch.compile's C++ on a CPU includes Python.h
if command -v "$PY" >/dev/null 2>&1 && ! "$PY" -c 'import os, sys, sysconfig; sys.exit(not os.path.isfile(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' 2>/dev/null; then
    missing+=("Python's headers for torch.compile on the CPU (python3-dev)")
fi
# torch.compile on a CPU (perf.compile=true, preset=gpu's toy runs, make test) compiles C++ with g++
command -v "${CXX:-g++}" >/dev/null 2>&1 || missing+=("a C++ compiler for torch.compile on the CPU (g++)")
libs=$("$LDCONFIG" -p 2>/dev/null || true)
for lib in libEGL.so.1:libegl1 libOpenGL.so.0:libopengl0 libEGL_mesa.so.0:libegl-mesa0; do
    name=${lib%%:*}
    grep -q "$name" <<<"$libs" || missing+=("$name (${lib#*:})")
done
# Mesa's DRI/gallium drivers (llvmpipe renders on the CPU); where they live moved between Mesa versions
if ! grep -qE 'libgallium|swrast_dri' <<<"$libs" && ! compgen -G "/usr/lib/*/dri/swrast_dri.so" >/dev/null \
    && ! compgen -G "/usr/lib/*/libgallium*.so" >/dev/null && ! compgen -G "/usr/lib*/dri/swrast_dri.so" >/dev/null; then
    missing+=("Mesa's software renderer (libgl1-mesa-dri)")
fi
if [ ${#missing[@]} -gt 0 ]; then
    {
        joined=$(printf '%s; ' "${missing[@]}")
        echo "shiftnorm: missing system prerequisites: ${joined%; }"
        echo "shiftnorm: on Debian/Ubuntu install them with: $APT_LINE"
        echo "shiftnorm: (elsewhere install the equivalents, then run with SHIFTNORM_SKIP_PREREQS=1)"
    } >&2
    exit 2
fi
