"""Where the repository's other parts are, for a package used from its source tree (make deps
installs it editable): the LOG record codec in tools/can, the programs in build/bin."""
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
CAN_TOOLS = REPO / "tools" / "can"
BIN = Path(os.environ.get("SCARA_BIN", REPO / "build" / "bin"))

if str(CAN_TOOLS) not in sys.path:
    sys.path.insert(0, str(CAN_TOOLS))


def program(name):
    """build/bin/NAME (or $SCARA_BIN/NAME); a clear error when it has not been built."""
    p = BIN / name
    if not p.exists():
        raise FileNotFoundError(f"{p} not found: run `make all` (or set SCARA_BIN)")
    return str(p)
