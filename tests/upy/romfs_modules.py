# Heap per firmware module on the unix port: imports the named modules one after another and prints what each
# import kept (gc.mem_free differences after collect) and the qstr pool after it; docs/memory.md reads them.
# Usage: romfs_modules.py IMAGE|- MODULE...   (IMAGE: mounted at /rom as the only source; "-": MICROPYPATH)
# Output: per module a "module NAME heap=B" line and micropython.qstr_info()'s line, then "total heap=B".
import gc
import micropython
import sys

rom = None
if sys.argv[1] != "-":
    import os
    import vfs

    rom = bytearray(os.stat(sys.argv[1])[6])
    with open(sys.argv[1], "rb") as f:
        f.readinto(rom)
    vfs.mount(vfs.VfsRom(rom), "/rom")
    sys.path[:] = ["/rom", "/rom/lib"]
gc.collect()
start = gc.mem_free()
micropython.qstr_info()
for name in sys.argv[2:]:
    gc.collect()
    before = gc.mem_free()
    __import__(name)
    gc.collect()
    print("module %s heap=%d" % (name, before - gc.mem_free()))
    micropython.qstr_info()
    if rom is not None:
        where = getattr(sys.modules[name], "__file__", "/rom/")  # (none on a build configured like the ESP8266)
        assert where.startswith("/rom/"), (name, where)
gc.collect()
print("total heap=%d" % (start - gc.mem_free()))
