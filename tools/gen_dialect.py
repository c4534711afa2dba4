"""Generate `params/mavlink/dragon.py` from `params/mavlink/dragon.xml` with the pinned pymavlink's mavgen.

The included common.xml (and what it includes) is taken from the installed pymavlink, so the committed module
depends only on the pinned pymavlink version. `python -m tools.gen_dialect [--check]`."""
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed module differs")
    args = ap.parse_args(argv)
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
