"""Generate `params/mavlink/dragon.py` from `params/mavlink/dragon.xml` with the pinned pymavlink's mavgen.

The included common.xml (and what it includes) is taken from the installed pymavlink, so the committed module
depends only on the pinned pymavlink version. `python -m tools.gen_dialect [--check]`.

`--install` copies the committed module (and its XML) into the installed pymavlink's dialect folder as the
`dragon` dialect, so the stock tools decode DRAGON_* messages: `mavlogdump.py --dialect dragon FILE.tlog`,
`MAVLINK_DIALECT=dragon` for mavutil, `mavproxy.py --dialect=dragon`. `make install` (and so `make test` and
`make sitl`) runs it; `--check-installed` exits 1 when the installed copy is missing or stale."""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

DIALECT_DIR = Path(__file__).resolve().parents[1] / "params" / "mavlink"
XML = DIALECT_DIR / "dragon.xml"
MODULE = DIALECT_DIR / "dragon.py"


def generate_source() -> str:
    """Return the generated Python source for the dialect."""
    import pymavlink
    from pymavlink.generator import mavgen

    defs = Path(pymavlink.__file__).parent / "dialects" / "v20"
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        for name in ("common.xml", "standard.xml", "minimal.xml"):
            shutil.copy(defs / name, t / name)
        shutil.copy(XML, t / "dragon.xml")
        opts = mavgen.Opts(output=str(t / "dragon"), wire_protocol=mavgen.mavparse.PROTOCOL_2_0,
                           language="Python3", validate=True, strict_units=False)
        if not mavgen.mavgen(opts, [str(t / "dragon.xml")]):
            raise RuntimeError("mavgen failed for dragon.xml")
        return (t / "dragon.py").read_text()


def pymavlink_dialect_dir() -> Path:
    import pymavlink
    return Path(pymavlink.__file__).parent / "dialects" / "v20"


def install() -> Path:
    """Copy dragon.py and dragon.xml into pymavlink's v20 dialects (MAVLink 2 only: our message ids are > 255,
    which MAVLink 1 cannot carry). Returns the installed module's path."""
    dest = pymavlink_dialect_dir()
    for src in (MODULE, XML):
        shutil.copyfile(src, dest / src.name)
    return dest / MODULE.name


def installed_is_current() -> bool:
    dest = pymavlink_dialect_dir() / MODULE.name
    return dest.exists() and dest.read_bytes() == MODULE.read_bytes()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed module differs")
    ap.add_argument("--install", action="store_true", help="install the committed module as pymavlink's 'dragon' "
                                                           "dialect")
    ap.add_argument("--check-installed", action="store_true", help="exit 1 if pymavlink's 'dragon' dialect is "
                                                                   "missing or differs from the committed module")
    args = ap.parse_args(argv)
    if args.install:
        try:
            print(f"installed {install()}")
        except OSError as e:
            print(f"cannot install the dialect into {pymavlink_dialect_dir()}: {e.strerror or e}", file=sys.stderr)
            return 1
        return 0
    if args.check_installed:
        ok = installed_is_current()
        print("pymavlink dialect 'dragon' is current" if ok else
              "pymavlink dialect 'dragon' is missing or stale: run python -m tools.gen_dialect --install")
        return 0 if ok else 1
    src = generate_source()
    if args.check:
        same = MODULE.exists() and MODULE.read_text() == src
        print("dialect module up to date" if same else "dialect module differs from dragon.xml")
        return 0 if same else 1
    MODULE.write_text(src)
    print(f"wrote {MODULE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
