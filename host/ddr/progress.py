# Progress of long work (sysid, tune --optimize, campaigns, sim demo/compare) on stderr: a rich bar on a terminal,
# one plain line a step otherwise (a log file or CI shows every step, a pipe is not filled with carriage returns).
import sys


class Reporter:
    """report(done, total, what=None) as each step of `total` ends; the bar closes at done == total."""

    def __init__(self, stream=None, label="ddr"):
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self._bar = None
        self._task = None

    def _live(self):
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def __call__(self, done, total, what=None):
        if not self._live():
            if what is None and done < total and done * 10 // total == (done - 1) * 10 // total:
                return  # plain lines: one per tenth of the work, each step that says what it did
            self.stream.write("%s: %d/%d%s\n" % (self.label, done, total, " " + what if what else ""))
            self.stream.flush()
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        if self._bar is None:
            self._bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TimeElapsedColumn(), console=Console(file=self.stream), transient=False)
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=total)
        self._bar.update(self._task, completed=done, total=total,
                         description="%s %s" % (self.label, what) if what else self.label)
        if done >= total:
            self.close()

    def close(self):
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
