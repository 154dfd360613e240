#!/bin/sh
# A 32-bit MicroPython unix port configured like the ESP8266 port (OBJ_REPR_C, 30-bit floats, 31-bit small ints,
# 16-byte GC blocks, the port's feature switches: mpconfigvariant.h here says which and why), on which the heap runs
# give the board's figures without a scale and the firmware's tests run at the board's float precision
# (docs/memory.md, "A 32-bit build configured like the board"). Not part of `make test`: it needs a MicroPython
# v1.28.0 source tree, which no package registry serves, and 32-bit libc (Debian: gcc-multilib).
#
# Usage: tests/esp8266like/build.sh MICROPYTHON_SRC [OUT_DIR [BOARD]]
#   MICROPYTHON_SRC: a checkout of MicroPython's v1.28.0 tag (only its ports/unix build is used; it is copied, not
#                    changed)
#   OUT_DIR:         where the copy is built (default build/esp8266like); the binary is OUT_DIR/micropython
#   BOARD:           master or slave: that board's firmware frozen in, as a custom ESP8266 firmware would have it
#                    (romfs.frozen_manifest; docs/memory.md, "Frozen")
# Then, e.g.:
#   DDR_MICROPYTHON=build/esp8266like/micropython .venv/bin/python -c \
#       "from ddr import romfs; print(romfs.heap_use('romfs', 'master'))"
#   build/esp8266like/micropython tests/upy_runner.py
#   (with BOARD=master in OUT_DIR build/esp8266frozen) DDR_MICROPYTHON=build/esp8266frozen/micropython \
#       .venv/bin/python -c "from ddr import romfs; print(romfs.heap_use('frozen', 'master'))"
set -eu
src=${1:?usage: $0 MICROPYTHON_SRC [OUT_DIR [master|slave]]}
here=$(cd "$(dirname "$0")" && pwd)
out=${2:-$here/../../build/esp8266like}
board=${3:-}
case "$board" in ""|master|slave) ;; *) echo "error: BOARD must be master or slave, not $board"; exit 2 ;; esac
test -f "$src/py/mpconfig.h" || { echo "error: $src is not a MicroPython source tree (no py/mpconfig.h)"; exit 2; }
grep -Eq '#define MICROPY_VERSION_MINOR \(?28\)?$' "$src/py/mpconfig.h" ||
    echo "warning: $src is not v1.28.x, the release the boards run"
echo 'int main(void){return 0;}' | cc -m32 -x c -o /dev/null - 2>/dev/null ||
    { echo "error: no 32-bit C library (Debian: apt-get install gcc-multilib)"; exit 2; }
rm -rf "$out/src"
mkdir -p "$out"
cp -a "$src" "$out/src"
mkdir -p "$out/src/ports/unix/variants/esp8266like"
variant="$out/src/ports/unix/variants/esp8266like"
cp "$here/mpconfigvariant.h" "$here/mpconfigvariant.mk" "$here/manifest.py" "$variant/"
if [ -n "$board" ]; then  # asyncio as before, then the board's modules, main.py left on the filesystem
    PYTHONPATH="$here/../../host" python3 -c "import sys; from ddr import romfs
sys.stdout.write(romfs.frozen_manifest(sys.argv[1], sys.argv[2], romfs.UNIX_FROZEN_BASE))" "$board" "$variant" \
        > "$variant/manifest.py"
fi
touch "$out/src/lib/micropython-lib/README.md"  # (py/mkrules.mk looks for it; the manifest needs nothing from there)
make -C "$out/src/mpy-cross" -j"$(nproc)"
make -C "$out/src/ports/unix" VARIANT=esp8266like -j"$(nproc)"
cp "$out/src/ports/unix/build-esp8266like/micropython" "$out/micropython"
"$out/micropython" -c "import sys; assert sys.maxsize == 2**31 - 1; print('built', sys.implementation)"
echo "$out/micropython"
