# esp8266like: 32-bit unix port configured like ports/esp8266 for heap measurements (tests/esp8266like/build.sh)
MICROPY_FORCE_32BIT = 1
MICROPY_PY_FFI = 0
MICROPY_PY_SSL = 0
MICROPY_PY_BTREE = 0
MICROPY_USE_READLINE = 0
MICROPY_PY_THREAD = 0
MICROPY_PY_TERMIOS = 1
MICROPY_VFS_LFS1 = 0
FROZEN_MANIFEST ?= $(VARIANT_DIR)/manifest.py
