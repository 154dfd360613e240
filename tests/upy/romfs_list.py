# Lists a ROMFS image as the board sees it: mounted through vfs.VfsRom at /rom, every file with its size.
# Usage: micropython romfs_list.py IMAGE   Output: one "PATH SIZE" line per file (PATH under /rom), then "files N".
import os
import sys
import vfs

with open(sys.argv[1], "rb") as f:
    rom = f.read()
vfs.mount(vfs.VfsRom(rom), "/rom")
n = 0


def walk(d):
    global n
    for name, kind, _, size in os.ilistdir(d):
        if kind == 0x4000:
            walk(d + "/" + name)
        else:
            print("%s/%s %d" % (d, name, size))
            n += 1


walk("/rom")
print("files %d" % n)
