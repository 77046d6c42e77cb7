"""Where the repository's other parts are, for a package used from its source tree (make deps
installs it editable): the programs in build/bin. (The LOG record codec is the scara_can
package, tools/can, an installed dependency.)"""
import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
BIN = Path(os.environ.get("SCARA_BIN", REPO / "build" / "bin"))


def program(name):
    """build/bin/NAME (or $SCARA_BIN/NAME); a clear error when it has not been built."""
    p = BIN / name
    if not p.exists():
        raise FileNotFoundError(f"{p} not found: run `make all` (or set SCARA_BIN)")
    return str(p)
