"""Output paths of the `dragon` commands, checked before the work that fills them: a flight is not flown, a
render not stepped, a volume not sampled for a file that cannot be written, and the failure names the option.

The check writes: permission bits say nothing for root (CI runs as root, and root may not create files in /proc
or on a read-only mount either), so a file is opened for append (and removed again if it was not there) and a
folder gets a temporary file created and deleted in it. Missing parent folders are created, as the commands do
when they write."""
from __future__ import annotations

import tempfile
from pathlib import Path

from tools.errors import CommandError


def _reason(e: OSError) -> str:
    return e.strerror or str(e)


def _check_ancestors(p: Path, path, option: str) -> None:
    """The nearest existing ancestor of `p` must be a folder (mkdir says only "File exists" when it is a file)."""
    for a in p.parents:
        if a.exists():
            if not a.is_dir():
                raise CommandError(f"{option} {str(path)!r}: {str(a)!r} is a file, not a folder")
            return


def check_output_file(path: str | Path, option: str) -> Path:
    """`path` as a Path once a file there can be written (CommandError "OPTION 'PATH': REASON" otherwise); a
    file that exists is left as it was."""
    p = Path(path)
    if p.is_dir():
        raise CommandError(f"{option} {str(path)!r}: is a folder, not a file")
    _check_ancestors(p, path, option)
    existed = p.exists()
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        with open(p, "ab"):
            pass
    except OSError as e:
        raise CommandError(f"{option} {str(path)!r}: {_reason(e)}") from None
    if not existed:
        try:
            p.unlink()
        except OSError:
            pass
    return p


def check_output_dir(path: str | Path, option: str) -> Path:
    """`path` as a Path once it is a folder a file can be created in (created if missing; CommandError "OPTION
    'PATH': REASON" otherwise)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CommandError(f"{option} {str(path)!r}: is a file, not a folder")
    _check_ancestors(p, path, option)
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as e:
        raise CommandError(f"{option} {str(path)!r}: {_reason(e)}") from None
    return p
