"""Writing files: the final path checked before any work, every write atomic.

Every file segjax writes (the command line's CSV and PNG, fit reports, figures, the paper run)
goes through here:

- :func:`output_path` resolves the path that will really be written (``noext`` + ``.png``
  becomes ``noext.png``), checks its format, refuses a folder, a device or another
  non-regular file, and a missing parent folder — before anything is computed;
- :func:`check_free` refuses an existing file unless ``overwrite``, and names an earlier
  write that was interrupted;
- :class:`Staged` writes each file into a temporary file beside it and renames it into place
  only when every file of the group is complete (``os.replace`` is atomic on POSIX and
  Windows). A failure or Ctrl-C before that leaves the old files untouched and no partial
  new one. Without ``overwrite`` the rename is a hard link, which fails if the file appeared
  in the meantime: nothing is ever replaced silently.
- A group of several files is committed under a marker ``<first file>.incomplete`` that is
  removed when the last rename is done; a run killed between two renames leaves the marker,
  and the next run says so.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

MARKER_SUFFIX = ".incomplete"
_LIVE: set[Path] = set()
"""Temporary files being written now (removed by :func:`remove_temporaries` on a hard exit)."""


def remove_temporaries() -> None:
    """Delete the temporary files of writes in progress (before a forced exit)."""
    for temporary in list(_LIVE):
        try:
            temporary.unlink()
        except OSError:
            pass
        _LIVE.discard(temporary)


def marker_of(path) -> Path:
    """The marker that says a group of files starting with ``path`` is incomplete."""
    path = Path(path)
    return path.with_name(path.name + MARKER_SUFFIX)


def output_path(path, *, formats=None, default_suffix=None, option="output") -> Path:
    """The path that will be written for ``path``, checked (nothing is written).

    Args:
        path: as given by the user.
        formats: allowed suffixes (lower case, with the dot), or None for any.
        default_suffix: appended when ``path`` has no suffix (``"map"`` → ``"map.png"``).
        option: how the user named it, for messages (``"--png"``).

    Raises:
        ValueError: a folder, a non-regular file (a device, a pipe), a missing parent folder,
            or a format that is not one of ``formats``.
    """
    raw, path = str(path), Path(path)
    if path.name in ("", ".", "..") or raw.endswith(("/", os.sep)):
        raise ValueError(f"{option} {raw!r} names a folder; give a file name")
    if path.is_dir():
        raise ValueError(f"{option} {raw!r} is a folder; give a file name")
    if path.exists() and not path.is_file():  # before a suffix turns /dev/null into a file
        raise ValueError(f"{option} {raw!r} exists and is not a regular file (a device or a "
                         "pipe); segjax writes only regular files")
    if formats is not None and path.name.lower() in formats:  # ".png": a suffix, no name
        raise ValueError(f"{option} {raw!r}: {path.name!r} is a suffix without a file "
                         f"name; give a name such as 'map{path.name}'")
    if default_suffix and not path.suffix:
        path = path.with_name(path.name + default_suffix)
    if formats is not None and path.suffix.lower() not in formats:
        raise ValueError(f"{option} {str(path)!r}: the format must be one of "
                         f"{', '.join(formats)} (from the file name); got "
                         f"{path.suffix or 'no suffix'!r}")
    if path.is_dir():
        raise ValueError(f"{option} {str(path)!r} is a folder; give a file name")
    if path.exists() and not path.is_file():
        raise ValueError(f"{option} {str(path)!r} exists and is not a regular file (a device "
                         "or a pipe); segjax writes only regular files")
    if not path.parent.is_dir():
        raise ValueError(f"{option} {str(path)!r}: folder {str(path.parent)!r} does not exist")
    if path.is_symlink() and not path.exists():
        raise ValueError(f"{option} {str(path)!r} is a link to a missing file "
                         f"({os.readlink(path)!r}); remove it or give another name")
    _check_writable_folder(path, option)
    return path


def _check_writable_folder(path: Path, option: str) -> None:
    """Create and remove a probe file beside ``path``: a folder that takes no new file (read
    only, or /proc) is refused before any work, not after it, naming the option."""
    try:
        handle, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe",
                                         dir=path.parent)
    except OSError as error:
        raise ValueError(f"{option} {str(path)!r}: folder {str(path.parent)!r} takes no new "
                         f"file ({error.strerror or error})") from None
    os.close(handle)
    os.unlink(probe)


def check_free(paths, overwrite: bool) -> None:
    """Refuse existing ``paths`` unless ``overwrite``; name an interrupted earlier write.

    Raises:
        FileExistsError: naming the first existing path, or the marker of an interrupted
            write of the same group (even when none of its files exists).
    """
    paths = [Path(p) for p in paths]
    if not paths or overwrite:
        return
    marker = marker_of(paths[0])
    if marker.exists():
        raise FileExistsError(f"an earlier write of {', '.join(map(str, paths))} was "
                              f"interrupted ({marker} is left): its files may be incomplete; "
                              "pass --overwrite (overwrite=True in Python) to replace them")
    for path in paths:
        if path.exists():
            raise FileExistsError(f"{path} exists; pass --overwrite (overwrite=True in Python) to "
                                  "replace it")


def _new_file_mode(path: Path) -> int:
    if path.is_file():
        return path.stat().st_mode & 0o7777
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class Staged:
    """A group of files written to temporary files and renamed into place together.

    Usage::

        with Staged(overwrite=False) as stage:
            write_csv(stage.path(csv_path))
            figure.savefig(stage.path(png_path), format="png")
            stage.commit()

    Leaving the block without :meth:`commit` (an error, Ctrl-C) deletes the temporary files
    and touches no final file.
    """

    def __init__(self, overwrite: bool = False):
        self.overwrite = overwrite
        self._files: list[tuple[Path, Path]] = []  # (temporary, final)
        self.committed = False

    def path(self, final) -> Path:
        """A temporary file beside ``final`` to write instead of it."""
        final = Path(final)
        handle, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp",
                                        dir=final.parent)
        os.close(handle)
        temporary = Path(name)
        _LIVE.add(temporary)
        self._files.append((temporary, final))
        return temporary

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for temporary, _ in self._files:
            if temporary.exists():
                temporary.unlink()
            _LIVE.discard(temporary)
        return False

    def commit(self) -> list[Path]:
        """Rename every temporary file onto its final path; returns the final paths."""
        finals = [final for _, final in self._files]
        check_free(finals, self.overwrite)
        for _, final in self._files:
            output_path(final)  # not replaced meanwhile by a folder or a device
        marker = marker_of(finals[0]) if len(finals) > 1 else None
        if marker is not None:
            marker.write_text("an interrupted write of:\n" + "".join(f"{p}\n" for p in finals),
                              encoding="utf-8")
        for temporary, final in self._files:
            os.chmod(temporary, _new_file_mode(final))
            _rename(temporary, final, self.overwrite)
        if marker is not None:
            marker.unlink()
        self.committed = True
        return finals


def _rename(temporary: Path, final: Path, overwrite: bool) -> None:
    if overwrite:
        os.replace(temporary, final)
        return
    try:
        os.link(temporary, final)  # fails if final exists: no silent replacement
    except FileExistsError:
        raise FileExistsError(f"{final} exists; pass --overwrite (overwrite=True in Python) to "
                              "replace it") from None
    except OSError as error:  # a file system without hard links
        if error.errno not in (errno.EPERM, errno.ENOTSUP, errno.EXDEV, errno.EMLINK):
            raise
        if final.exists():
            raise FileExistsError(f"{final} exists; pass --overwrite (overwrite=True in Python) to "
                                  "replace it") from None
        os.replace(temporary, final)
        return
    temporary.unlink()


def write_text(path, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    check_free([path], overwrite)
    with Staged(overwrite) as stage:
        stage.path(path).write_text(text, encoding="utf-8")
        stage.commit()
    return path


def save_figure(figure, path, *, overwrite: bool = False, **options) -> Path:
    """``figure.savefig`` to ``path`` atomically, in the format of its suffix."""
    path = Path(path)
    check_free([path], overwrite)
    with Staged(overwrite) as stage:
        figure.savefig(stage.path(path), format=path.suffix.lstrip(".").lower() or "png",
                       **options)
        stage.commit()
    return path
