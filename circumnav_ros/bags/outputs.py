"""
Outputs of the offline tools: checked before anything is written, put in place atomically.

Every output (a file, or a rosbag2 bag directory) of a command is built in a private
temporary directory beside it, ``.<name>.circumnav-tmp-<pid>-<random>``, and moved to its
path only when the whole command succeeded; the outputs of one command move together or not
at all, and an interrupt (SIGINT, SIGTERM) while they move is held until they are back out
or all in. The rules, all checked before anything is written:

- an existing path is replaced only with ``force``, and only by the same kind (a file by a
  file, a bag by a bag directory); the old one stays whole until the new one is complete
  (``renameat2(RENAME_EXCHANGE)``; where the file system cannot, two renames);
- a symbolic link is never written through, not even with ``force``;
- no output is, holds or lies inside an input (the input bag, the params file), and no two
  outputs of one command share a path.

Temporary directories left by a process that no longer runs (``kill -9``) are removed when
the next command writes into that directory; nothing else there is touched.
"""
from __future__ import annotations

import ctypes
import enum
import errno
import os
from pathlib import Path
import re
import shutil
import stat
import tempfile
from types import TracebackType
from typing import NamedTuple, Sequence

from circumnav_ros.bags.errors import OutputError
from circumnav_ros.process.interrupts import INTERRUPTS

TMP_TAG = '.circumnav-tmp-'
_REMNANT = re.compile(r'\.(?P<name>.+)\.circumnav-tmp-(?P<pid>[0-9]+)-[a-z0-9_]+')
_REPLACED = '.replaced'  # the old output, set aside when the file system cannot exchange
_AT_FDCWD, _NOREPLACE, _EXCHANGE = -100, 1, 2
_UNSUPPORTED = {errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP}


class Kind(enum.Enum):
    """What an output is: a file, or a rosbag2 bag directory."""

    FILE = 'file'
    BAG = 'bag'


class Output(NamedTuple):
    """One output of a command: the option that names it, its path and its kind."""

    option: str
    path: Path | None
    kind: Kind = Kind.FILE


def _load_renameat2():
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_RENAMEAT2 = _load_renameat2()


def _renameat2(src: Path, dst: Path, flags: int) -> bool:
    """Rename with ``renameat2`` flags; False when the system or file system cannot."""
    if _RENAMEAT2 is None:
        return False
    if _RENAMEAT2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), flags) == 0:
        return True
    err = ctypes.get_errno()
    if err in _UNSUPPORTED:
        return False
    raise OSError(err, os.strerror(err), str(dst))


def _move_new(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst``, which must not exist."""
    if not _renameat2(src, dst, _NOREPLACE):
        if os.path.lexists(dst):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst))
        os.rename(src, dst)


def _swap(src: Path, dst: Path) -> None:
    """Exchange ``src`` and ``dst`` (both exist); set ``dst`` aside where that cannot be."""
    if _renameat2(src, dst, _EXCHANGE):
        return
    aside = src.with_name(src.name + _REPLACED)
    os.rename(dst, aside)
    try:
        os.rename(src, dst)
    except BaseException:
        os.rename(aside, dst)
        raise
    os.rename(aside, src)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # another user's process, or no pid of ours: keep
    return True


def remove_remnants(directory: Path) -> list[Path]:
    """
    Remove the temporary directories of dead circumnav processes in ``directory``.

    Only directories named ``.<name>.circumnav-tmp-<pid>-<random>`` whose process is gone
    are removed; an old output that such a process had set aside and not yet replaced is
    put back first. Return the removed paths.
    """
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        match = _REMNANT.fullmatch(entry.name)
        if match is None or not entry.is_dir(follow_symlinks=False) \
                or _alive(int(match['pid'])):
            continue
        path = Path(entry.path)
        name = match['name']
        aside = path / (name + _REPLACED)
        if os.path.lexists(aside) and not os.path.lexists(path.parent / name):
            os.rename(aside, path.parent / name)
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _within(a: Path, b: Path) -> bool:
    """Return whether ``a`` is ``b`` or lies inside it (resolved, or the same file)."""
    if a == b or b in a.parents:
        return True
    ident = _identity(b)
    return ident is not None and any(_identity(p) == ident for p in (a, *a.parents))


def _existing_kind(path: Path) -> Kind | None:
    st = os.lstat(path)
    if stat.S_ISREG(st.st_mode):
        return Kind.FILE
    if stat.S_ISDIR(st.st_mode) and (path / 'metadata.yaml').is_file():
        return Kind.BAG
    return None


def _refuse_link(out: Output, path: Path) -> None:
    if path.is_symlink():
        raise OutputError(f'{out.option} {out.path}: a symbolic link; never written through '
                          '(not even with --force)')


class Outputs:
    """
    The outputs of one command, checked now, built in temporary places, moved in together.

    Parameters
    ----------
    outputs : sequence of Output
        The outputs; those whose path is None are not written.
    inputs : sequence of (label, path)
        What the outputs must not touch (e.g. ``('input bag', bag)``, ``('--config', f)``);
        None paths are skipped.
    force : bool
        Replace an existing output of the same kind.

    Use as ``with Outputs(...) as staged:``; ``staged[option]`` is the path to write that
    output to. Raises OutputError (one line) when a rule is broken.

    """

    def __init__(self, outputs: Sequence[Output],
                 inputs: Sequence[tuple[str, str | Path | None]] = (),
                 force: bool = False) -> None:
        self.force = force
        self.outputs = [o._replace(path=Path(o.path)) for o in outputs if o.path is not None]
        self.targets = [self._target(o) for o in self.outputs]
        self._tmp: list[Path] = []
        for out, target in zip(self.outputs, self.targets):
            for label, path in inputs:
                if path is not None:
                    self._check_input(out, target, label, Path(path))
            self._check_target(out, target)
        for i, (a, ta) in enumerate(zip(self.outputs, self.targets)):
            for b, tb in zip(self.outputs[i + 1:], self.targets[i + 1:]):
                if _within(ta, tb) or _within(tb, ta):
                    raise OutputError(f'{a.option} {a.path} and {b.option} {b.path}: the same '
                                      'path (or one inside the other); give each its own')

    @staticmethod
    def _target(out: Output) -> Path:
        path = out.path
        assert path is not None
        if path.name in ('', '.', '..'):
            raise OutputError(f'{out.option} {path}: not a file name')
        _refuse_link(out, path)
        if not path.parent.is_dir():
            raise OutputError(f'{out.option} {path}: directory {path.parent} does not exist')
        return path.parent.resolve() / path.name

    def _check_target(self, out: Output, target: Path) -> None:
        _refuse_link(out, target)
        if not os.path.lexists(target):
            return
        if not self.force:
            raise OutputError(f'{out.option} {out.path}: exists already, not overwriting '
                              '(--force replaces it)')
        if _existing_kind(target) is not out.kind:
            what = 'a regular file' if out.kind is Kind.FILE else 'a rosbag2 bag directory'
            raise OutputError(f'{out.option} {out.path}: exists and is not {what}; not '
                              'replacing it, not even with --force')

    @staticmethod
    def _check_input(out: Output, target: Path, label: str, path: Path) -> None:
        source = path.resolve()
        if _within(target, source) and not _within(source, target):
            raise OutputError(f'{out.option} {out.path}: inside the {label} {path}; nothing '
                              'is written there')
        if _within(target, source):
            raise OutputError(f'{out.option} {out.path}: is the {label} {path}; an input is '
                              'never overwritten')
        if _within(source, target):
            raise OutputError(f'{out.option} {out.path}: holds the {label} {path}; an input '
                              'is never overwritten')

    def __enter__(self) -> dict[str, Path]:
        """Remove dead remnants, make the temporary directories; return option -> path."""
        for parent in dict.fromkeys(t.parent for t in self.targets):
            remove_remnants(parent)
        staged = {}
        try:
            for out, target in zip(self.outputs, self.targets):
                prefix = f'.{target.name}{TMP_TAG}{os.getpid()}-'
                try:
                    self._tmp.append(Path(tempfile.mkdtemp(prefix=prefix, dir=target.parent)))
                except OSError as exc:
                    raise OutputError(f'{out.option} {out.path}: cannot write in '
                                      f'{target.parent} ({exc.strerror or exc})') from None
                staged[out.option] = self._tmp[-1] / target.name
        except BaseException:
            self._remove_tmp()
            raise
        return staged

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Move every output in (on success); remove the temporary directories."""
        with INTERRUPTS.held(raise_pending=exc_type is None):
            try:
                if exc_type is None:
                    self._commit()
            finally:
                self._remove_tmp()

    def _commit(self) -> None:
        done: list[tuple[Path, Path, bool]] = []
        try:
            for out, target, tmp in zip(self.outputs, self.targets, self._tmp):
                staged = tmp / target.name
                if not os.path.lexists(staged):
                    raise RuntimeError(f'{out.option} {out.path}: the command wrote nothing')
                self._check_target(out, target)
                exists = os.path.lexists(target)
                try:
                    (_swap if exists else _move_new)(staged, target)
                except OSError as err:
                    raise OutputError(f'{out.option} {out.path}: cannot write '
                                      f'({err.strerror or err})') from None
                done.append((staged, target, exists))
            INTERRUPTS.check()  # a signal held while they moved in: all out again
        except BaseException:
            for staged, target, exists in reversed(done):
                if exists:
                    _swap(staged, target)  # the old one back
                else:
                    _move_new(target, staged)
            raise

    def _remove_tmp(self) -> None:
        for tmp in self._tmp:
            shutil.rmtree(tmp, ignore_errors=True)
        self._tmp = []
