#!/bin/sh
# The system libraries hpsp needs beside its Python packages: EGL and Mesa's software OpenGL
# (offscreen rendering, MUJOCO_GL=egl) and OpenAL (ViZDoom's sound). On Debian or Ubuntu as root
# (how CI runs) the missing ones are installed with apt-get; otherwise one line names them.
# `make` runs this before installing the Python packages.
PACKAGES="libegl1 libgl1-mesa-dri libopenal1"
if ! command -v dpkg-query >/dev/null 2>&1; then
    echo "hpsp: not a Debian system: install EGL, Mesa's OpenGL and OpenAL (libopenal.so.1) yourself"
    exit 0
fi
missing=""
for p in $PACKAGES; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "hpsp: installing$missing"
    { apt-get install -y --no-install-recommends $missing >/dev/null 2>&1 ||
      { apt-get update >/dev/null 2>&1 && apt-get install -y --no-install-recommends $missing >/dev/null 2>&1; }; } &&
        exit 0
    echo "hpsp: apt-get could not install$missing; install them (ViZDoom's audio is silent without libopenal1)"
else
    echo "hpsp: missing system packages: sudo apt-get install$missing (ViZDoom's audio is silent without libopenal1)"
fi
exit 0
