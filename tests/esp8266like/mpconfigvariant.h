// esp8266like: the unix port built 32-bit (i386) and configured like ports/esp8266 (ESP8266_GENERIC,
// FLASH_2M_ROMFS) wherever a setting changes the size or number of GC heap objects. Built by tests/esp8266like/build.sh (docs/memory.md).

// Same feature level as ports/esp8266/mpconfigport.h (and the unix standard variant).
#define MICROPY_CONFIG_ROM_LEVEL (MICROPY_CONFIG_ROM_LEVEL_EXTRA_FEATURES)

// --- ports/esp8266/mpconfigport.h: "Disable items from the extra level that are not wanted." (all of them)
#define MICROPY_COMP_MODULE_CONST               (0)
#define MICROPY_COMP_TRIPLE_TUPLE_ASSIGN        (0)
#define MICROPY_COMP_RETURN_IF_EXPR             (0)
#define MICROPY_OPT_LOAD_ATTR_FAST_PATH         (0)
#define MICROPY_OPT_MAP_LOOKUP_CACHE            (0)
#define MICROPY_OPT_MPZ_BITWISE                 (0)
#define MICROPY_OPT_MATH_FACTORIAL              (0)
#define MICROPY_REPL_EMACS_KEYS                 (0)
#define MICROPY_PY_BUILTINS_COMPLEX             (0)
#define MICROPY_MODULE___FILE__                 (0)
#define MICROPY_PY_DELATTR_SETATTR              (0)
#define MICROPY_PY_BUILTINS_STR_CENTER          (0)
#define MICROPY_PY_BUILTINS_STR_PARTITION       (0)
#define MICROPY_PY_BUILTINS_STR_SPLITLINES      (0)
#define MICROPY_PY_BUILTINS_SLICE_INDICES       (0)
#define MICROPY_PY_BUILTINS_COMPILE             (0)
#define MICROPY_PY_BUILTINS_EXECFILE            (0)
#define MICROPY_PY_BUILTINS_NOTIMPLEMENTED      (0)
#define MICROPY_PY_BUILTINS_POW3                (0)
#define MICROPY_PY_MATH_CONSTANTS               (0)
#define MICROPY_PY_MATH_SPECIAL_FUNCTIONS       (0)
#define MICROPY_PY_MATH_FACTORIAL               (0)
#define MICROPY_PY_MATH_ISCLOSE                 (0)
#define MICROPY_PY_SYS_PS1_PS2                  (0)
#define MICROPY_PY_BINASCII_CRC32               (0)
#define MICROPY_PY_RANDOM_EXTRA_FUNCS           (0)

// --- object representation and floats: 30-bit floats inside the mp_obj_t, no boxed floats
#define MICROPY_OBJ_REPR            (MICROPY_OBJ_REPR_C)
#define MICROPY_FLOAT_IMPL          (MICROPY_FLOAT_IMPL_FLOAT)
#define MICROPY_FLOAT_FORMAT_IMPL   (MICROPY_FLOAT_FORMAT_IMPL_BASIC)
#define MICROPY_LONGINT_IMPL        (MICROPY_LONGINT_IMPL_MPZ)

// --- GC, qstr and allocation sizes (the py/mpconfig.h defaults, which esp8266 keeps, stated explicitly)
#define MICROPY_BYTES_PER_GC_BLOCK      (4 * MP_BYTES_PER_OBJ_WORD)  // 16 bytes on i386, as on the ESP8266
#define MICROPY_ALLOC_QSTR_CHUNK_INIT   (128)
#define MICROPY_QSTR_BYTES_IN_HASH      (2)
#define MICROPY_QSTR_BYTES_IN_LEN       (1)
#define MICROPY_GC_STACK_ENTRY_TYPE     uint16_t
#define MICROPY_ALLOC_LEXER_INDENT_INIT (8)
#define MICROPY_ALLOC_PARSE_RULE_INIT   (48)
#define MICROPY_ALLOC_PARSE_RULE_INC    (8)
#define MICROPY_ALLOC_PARSE_RESULT_INC  (8)
#define MICROPY_ALLOC_PARSE_CHUNK_INIT  (64)

// --- what mp_raw_code_t holds: no save support, no settrace; native emitter + inline asm as on esp8266
// (MICROPY_EMIT_XTENSA + MICROPY_EMIT_INLINE_XTENSA there; MICROPY_EMIT_X86 comes from ports/unix/mpconfigport.h
// on i386, and the xtensa inline assembler is compiled in only so that MICROPY_EMIT_INLINE_ASM's fields exist)
#define MICROPY_PERSISTENT_CODE_LOAD    (1)
#define MICROPY_PERSISTENT_CODE_SAVE    (0)
#define MICROPY_PY_SYS_SETTRACE         (0)
#define MICROPY_EMIT_X86                (1)
#define MICROPY_EMIT_INLINE_XTENSA      (1)
#define MICROPY_ENABLE_SOURCE_LINE      (1)
#define MICROPY_PY_FUNCTION_ATTRS       (1)

#define MICROPY_WARNINGS                (1)
#define MICROPY_PY_STR_BYTES_CMP_WARN   (1)
#define MICROPY_PY_HASHLIB_MD5          (0)
#define MICROPY_PY_HASHLIB_SHA1         (0)

// The unix port's common extras (sys.atexit, os.getenv, time, select, machine.mem*, VfsRom without ioctl ...).
#include "../mpconfigvariant_common.h"

// --- overrides of what mpconfigvariant_common.h set unconditionally
#undef MICROPY_ERROR_REPORTING
#define MICROPY_ERROR_REPORTING         (MICROPY_ERROR_REPORTING_NORMAL)  // esp8266 (ESP8266_GENERIC 2M)
#undef MICROPY_EMERGENCY_EXCEPTION_BUF_SIZE
#define MICROPY_EMERGENCY_EXCEPTION_BUF_SIZE (0)  // esp8266: the py/mpconfig.h default (allocated on demand)
