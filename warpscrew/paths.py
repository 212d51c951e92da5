"""Output paths belong to the user, never to the scene (issue 30).

A scene file travels (downloaded, shared, run in sweeps on shared hosts), so nothing in it may
choose where a file is written. Two rules:

* **Derived names** (the default checkpoint ``NAME.ckpt``, recordings, result tables) are built
  by :func:`derived_path` from :func:`safe_stem` of the scene's name: one path component with no
  separator, no ``..``, no drive or absolute prefix, no control or shell-special characters,
  at most ``STEM_MAX`` characters. The file lands in the working folder, or in the folder the
  user named on the command line (``--output-dir``).
* **Paths the user gave on the command line** (``--record``, ``--usd``, ``--checkpoint``,
  ``--output-dir``) are checked by :func:`check_output_file` / :func:`check_output_dir` before
  any work: the folder exists and is writable, and a file path is not a folder. A failure is a
  :class:`~warpscrew.SceneError` naming the option and the path (one line, exit 2 on the CLI).

Nothing here creates a file or a folder: a refused run leaves nothing behind.
"""

from __future__ import annotations

import os
import re
import unicodedata

from .errors import SceneError

#: the longest stem kept (file systems allow 255 bytes per component; suffixes need room)
STEM_MAX = 64
#: characters kept in a stem; everything else becomes "_"
_KEEP = re.compile(r"[^A-Za-z0-9._+-]")


def safe_stem(name: object, fallback: str = "scene") -> str:
    """A file-name stem from ``name`` that cannot leave the folder it is joined to.

    Letters, digits and ``._+-`` are kept, every other character (separators ``/`` and ``\\``,
    ``:``, control characters, spaces, quotes, non-ASCII) becomes ``_``; leading dots and
    dashes are stripped (no hidden files, ``..``, or names read as options), as are runs of
    dots; the result is cut to ``STEM_MAX`` characters. An empty result is ``fallback``.

    >>> safe_stem("/some/other/dir/x")
    'some_other_dir_x'
    >>> safe_stem("../../etc/passwd")
    'etc_passwd'
    """
    text = unicodedata.normalize("NFKC", str(name))
    text = _KEEP.sub("_", text)
    text = re.sub(r"\.{2,}", ".", text)
    text = re.sub(r"_{2,}", "_", text)
    text = text.lstrip("._-").rstrip("._ ")
    text = text[:STEM_MAX].rstrip("._ ")
    return text or fallback


def derived_path(name: object, suffix: str, folder: str | None = None) -> str:
    """``<folder>/<safe_stem(name)><suffix>``; ``folder`` None: the working folder (a bare
    file name). ``suffix`` is ours (".ckpt", ".rrd"), never the scene's."""
    stem = safe_stem(name)
    file = stem + suffix
    return file if folder is None else os.path.join(folder, file)


def _describe(path: str) -> str:
    return path if path else "''"


def check_output_dir(option: str, path: str | os.PathLike[str], *, may_create: bool = False) -> str:
    """``path`` is an existing, writable folder (``--output-dir``); with ``may_create`` (the
    sweep's ``--out``) it may also be a new folder in an existing, writable one. Returns it
    as a string."""
    text = os.fspath(path)
    if not isinstance(text, str) or not text or "\0" in text:
        raise SceneError(option, None, text, message=f"{option} = {text!r}; expected a folder")
    if may_create and not os.path.exists(text):
        parent = os.path.dirname(os.path.normpath(text)) or "."
        if not os.path.isdir(parent):
            raise SceneError(
                option,
                None,
                text,
                message=f"{option} = {text!r}: {parent!r} "
                + ("is a file" if os.path.exists(parent) else "does not exist")
                + " (only the last folder is created)",
            )
        if not os.access(parent, os.W_OK | os.X_OK):
            raise SceneError(
                option, None, text, message=f"{option} = {text!r}: {parent!r} is not writable"
            )
        return text
    if not os.path.isdir(text):
        what = "is a file" if os.path.exists(text) else "does not exist"
        raise SceneError(
            option, None, text, message=f"{option} = {text!r}: {what}; expected an existing folder"
        )
    if not os.access(text, os.W_OK | os.X_OK):
        raise SceneError(
            option, None, text, message=f"{option} = {text!r}: the folder is not writable"
        )
    return text


def check_output_file(
    option: str, path: str | os.PathLike[str], suffixes: tuple[str, ...] = ()
) -> str:
    """``path`` can be written as a file: it is not a folder, its folder exists and is
    writable, and an existing file there is writable. ``suffixes``: the accepted endings
    (empty: any). Returns the path as given."""
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip() or "\0" in text:
        raise SceneError(option, None, text, message=f"{option} = {text!r}; expected a file path")
    if any(unicodedata.category(c) == "Cc" for c in text):
        raise SceneError(
            option,
            None,
            text,
            message=f"{option} = {text!r}; expected a file path without control characters",
        )
    if text.endswith(("/", os.sep)) or os.path.isdir(text):
        raise SceneError(
            option, None, text, message=f"{option} = {text!r} is a folder; expected a file path"
        )
    if suffixes and not text.lower().endswith(tuple(s.lower() for s in suffixes)):
        raise SceneError(
            option,
            None,
            text,
            message=f"{option} = {text!r}; expected a file ending " + " or ".join(suffixes),
        )
    folder = os.path.dirname(text) or "."
    if not os.path.isdir(folder):
        raise SceneError(
            option,
            None,
            text,
            message=f"{option} = {text!r}: the folder {folder!r} does not exist "
            "(create it first; nothing is created for you)",
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SceneError(
            option,
            None,
            text,
            message=f"{option} = {text!r}: the folder {folder!r} is not writable",
        )
    if os.path.exists(text) and not os.access(text, os.W_OK):
        raise SceneError(
            option, None, text, message=f"{option} = {text!r}: the file exists and is not writable"
        )
    return text
