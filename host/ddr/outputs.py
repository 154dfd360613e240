# Output files of every command: checked before any work (folder there and writable, a plot's format from its suffix),
# then written all or none: each to a temporary file beside it, renamed into place only when every one is written.
import os
import tempfile

from ddr.errors import DdrError


def _image_types():
    from ddr import plot

    return plot.image_types()


def _same(a, b):
    """a and b name one file: the same path once links are resolved, or (both existing) the same inode."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # (one of them does not exist yet)
        return False


def check(files=(), plots=(), folders=(), inputs=()):
    """files, plots: (flag, path) pairs, path None or "-" when not asked for; folders: (flag, path) of a folder that
    will be made if missing; inputs: (flag, path) of files the command reads, which no output may overwrite.
    Raises DdrError naming the first output that cannot be written."""
    asked = [(flag, path) for flag, path in list(files) + list(plots) if path and path != "-"]
    for i, (flag, path) in enumerate(asked):
        for other_flag, other in asked[:i]:
            if _same(path, other):
                raise DdrError("%s %s and %s %s are the same file: give each output its own name" % (
                    other_flag, other, flag, path))
        for in_flag, source in inputs:
            if source and source != "-" and _same(path, source):
                raise DdrError("%s %s is %s, which this command reads: give the output another name" % (
                    flag, path, "the input " + source if in_flag is None else "%s %s" % (in_flag, source)))
    for flag, path in list(files) + list(plots):
        if not path or path == "-":
            continue
        if os.path.isdir(path):
            raise DdrError("cannot write %s %s: it is a folder, give a file name" % (flag, path))
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise DdrError("cannot write %s %s: no folder %s (make it first)" % (flag, path, folder))
        if not os.access(folder, os.W_OK | os.X_OK):
            raise DdrError("cannot write %s %s: the folder %s is not writable" % (flag, path, folder))
    kinds = None
    for flag, path in plots:
        if not path:
            continue
        kinds = kinds or _image_types()
        ext = os.path.splitext(path)[1].lower().lstrip(".")
        if ext not in kinds:
            raise DdrError("cannot write %s %s: a plot's file name must end in one of .%s" % (
                flag, path, ", .".join(sorted(kinds))))
    for flag, path in folders:
        if os.path.exists(path) and not os.path.isdir(path):
            raise DdrError("cannot write into %s %s: it is a file, not a folder" % (flag, path))
        parent = path
        while not os.path.isdir(parent):  # the nearest folder that exists must let us make the rest
            parent = os.path.dirname(os.path.abspath(parent))
        if not os.access(parent, os.W_OK | os.X_OK):
            raise DdrError("cannot make %s %s: the folder %s is not writable" % (flag, path, parent))


def make_folder(flag, path):
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise DdrError("cannot make %s %s: %s" % (flag, path, exc.strerror)) from None


def write_all(outputs):
    """outputs: (path, write) pairs, write(temp_path) writing the file (a temp path with the same suffix, so a plot
    keeps its format). Every file is written to its temp first; only if all succeed are they renamed into place
    (os.replace). On any failure every temp goes and no output is touched. Returns the paths written."""
    temps = []
    try:
        for path, write in outputs:
            folder, base = os.path.split(os.path.abspath(path))
            try:
                fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + base + ".", suffix=os.path.splitext(base)[1])
                os.close(fd)
                temps.append((tmp, path))
                write(tmp)
            except DdrError:
                raise
            except OSError as exc:
                raise DdrError("cannot write %s: %s" % (path, exc.strerror or exc)) from None
        for tmp, path in temps:
            mode = 0o666 & ~_umask()
            os.chmod(tmp, mode)  # mkstemp makes it 0600: the output gets the mode a plain open() would give
            os.replace(tmp, path)
    except BaseException:
        for tmp, _ in temps:
            try:
                os.remove(tmp)
            except OSError:
                pass
        raise
    return [p for _, p in temps]


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
