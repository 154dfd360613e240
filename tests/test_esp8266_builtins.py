# The firmware uses nothing the ESP8266 build leaves out. The unix port the tests run on has the EXTRA feature level
# whole; ports/esp8266/mpconfigport.h (v1.28.0) turns these items of it off again, so code that uses one passes
# every test here and raises NameError or AttributeError on the board, or, for __setattr__ and __delattr__ methods,
# is silently not called there. Each item was checked missing on a 32-bit build configured like the port
# (tests/esp8266like/, docs/memory.md "A 32-bit build configured like the board").
# (CPython only: it reads the sources; tests/firmware/ is run under the unix port too, tests/upy_runner.py)
import ast
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
BOARD_CODE = sorted(p for d in ("common", "master", "slave") for p in (FIRMWARE / d).glob("*.py")
                    if p.name != "manifest.py")

# MICROPY_PY_BUILTINS_COMPILE, _EXECFILE, _COMPLEX, _NOTIMPLEMENTED; MICROPY_MODULE___FILE__ (delattr and setattr
# stay: MICROPY_CPYTHON_COMPAT has them)
NAMES = {"compile", "execfile", "complex", "NotImplemented", "__file__"}
# MICROPY_PY_DELATTR_SETATTR: a class's own __setattr__ / __delattr__ is never called
HOOKS = {"__setattr__", "__delattr__"}
# MICROPY_PY_BUILTINS_STR_CENTER, _STR_PARTITION, _STR_SPLITLINES, _SLICE_INDICES (on any object: a false alarm
# costs a rename, a miss costs a board)
METHODS = {"center", "partition", "rpartition", "splitlines", "indices"}
# MICROPY_PY_MATH_CONSTANTS, _MATH_SPECIAL_FUNCTIONS (erf .. lgamma, log2, log10, expm1, the hyperbolic functions:
# py/modmath.c), _MATH_FACTORIAL, _MATH_ISCLOSE; _BINASCII_CRC32; _RANDOM_EXTRA_FUNCS (random keeps getrandbits and
# seed only); MICROPY_PY_SYS_EXC_INFO, _SYS_ATEXIT
MODULE_ATTRS = {"math": {"inf", "nan", "tau", "erf", "erfc", "gamma", "lgamma", "factorial", "isclose", "log2",
                         "log10", "expm1", "sinh", "cosh", "tanh", "asinh", "acosh", "atanh"},
                "binascii": {"crc32"},
                "random": {"randrange", "randint", "choice", "random", "uniform"},
                # off by default in py/mpconfig.h, so off on the board, but on in the unix port's variants (the 32-bit
                # build's too: it cannot catch these)
                "sys": {"exc_info", "atexit"}}


def missing_on_the_board(source, filename="<firmware>"):
    """(line, what) for every use of an item the ESP8266 build does not have."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Name) and node.id in NAMES:
            found.append((node.lineno, node.id))
        elif isinstance(node, ast.FunctionDef) and node.name in HOOKS:
            found.append((node.lineno, "def " + node.name))
        elif isinstance(node, ast.ImportFrom) and node.module in MODULE_ATTRS:
            found += [(node.lineno, "%s.%s" % (node.module, a.name)) for a in node.names
                      if a.name in MODULE_ATTRS[node.module]]
        elif isinstance(node, ast.Constant) and isinstance(node.value, complex):  # MICROPY_PY_BUILTINS_COMPLEX
            found.append((node.lineno, "complex literal"))
        elif isinstance(node, ast.Attribute):
            if node.attr in METHODS:
                found.append((node.lineno, "." + node.attr))
            elif isinstance(node.value, ast.Name) and node.attr in MODULE_ATTRS.get(node.value.id, ()):
                found.append((node.lineno, "%s.%s" % (node.value.id, node.attr)))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "pow" \
                and len(node.args) == 3:  # MICROPY_PY_BUILTINS_POW3
            found.append((node.lineno, "pow(x, y, z)"))
    return sorted(found)


def test_the_scan_finds_each_kind_of_item():
    src = ("import math\nimport random\ndelattr(m, 'x')\ny = __file__\nz = s.partition(',')\nw = math.isclose(1, 2)\n"
           "v = random.randint(1, 2)\nu = pow(2, 3, 5)\nt = math.sqrt(2) + pow(2, 3)\n"
           "class K:\n    def __setattr__(self, n, v):\n        pass\nfrom math import log10, sqrt\nz = 2j\n"
           "import sys\ne = sys.exc_info()\n")
    assert [w for _, w in missing_on_the_board(src)] == ["__file__", ".partition", "math.isclose", "random.randint",
                                                          "pow(x, y, z)", "def __setattr__", "math.log10",
                                                          "complex literal", "sys.exc_info"]


@pytest.mark.parametrize("path", BOARD_CODE, ids=lambda p: "%s/%s" % (p.parent.name, p.name))
def test_board_code_uses_only_what_the_esp8266_build_has(path):
    assert len(BOARD_CODE) > 30
    assert missing_on_the_board(path.read_text(), str(path)) == []
