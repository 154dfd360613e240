# Runs the plain test_* functions of tests/firmware/test_*.py under the MicroPython unix port (pytest is CPython's).
# Usage, from the repository root: micropython tests/upy_runner.py [name-filter]
import os
import sys

HERE = "tests/firmware"
for p in ("firmware", ".", HERE):
    if p not in sys.path:
        sys.path.insert(0, p)


def main():
    pattern = sys.argv[1] if len(sys.argv) > 1 else ""
    files = sorted(f for f in os.listdir(HERE) if f.startswith("test_") and f.endswith(".py"))
    if not files:
        print("upy_runner: no test files in " + HERE)
        sys.exit(5)
    passed = 0
    failed = []
    for f in files:
        mod = __import__(f[:-3])
        for name in sorted(dir(mod)):
            if not name.startswith("test_") or pattern not in name:
                continue
            try:
                getattr(mod, name)()
                passed += 1
            except Exception as exc:  # report and go on: every failure is listed
                failed.append(f + "::" + name)
                print("FAIL " + f + "::" + name)
                sys.print_exception(exc)
    print("upy_runner: %d passed, %d failed (MicroPython %s)" % (passed, len(failed), sys.version))
    if not passed and not failed:
        sys.exit(5)
    sys.exit(1 if failed else 0)


main()
