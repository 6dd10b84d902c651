"""``python -m hardware.emulate <egm|tracker|sensor|thrower|rws> '<json config>'``.

Each prints ``READY {ports}`` once it listens and runs until SIGTERM, its ``max_s`` or its
parent's death (``parent_pid``). :class:`hardware.emulate.cell.EmulatedCell` builds the configs.
"""

from __future__ import annotations

import json
import sys


def main(argv: list[str]) -> None:
    if len(argv) != 2 or argv[0] not in ("egm", "tracker", "sensor", "thrower", "rws"):
        sys.exit("usage: python -m hardware.emulate <egm|tracker|sensor|thrower|rws> '<json config>'")
    device, cfg = argv[0], json.loads(argv[1])
    if device == "egm":
        from hardware.emulate.egm_robot import main as run
    elif device == "tracker":
        from hardware.emulate.world import main as run
    elif device == "sensor":
        from hardware.emulate.sensor import main as run
    elif device == "thrower":
        from hardware.emulate.thrower import main as run
    else:
        from hardware.emulate.rws import main as run
    run(cfg)


if __name__ == "__main__":
    main(sys.argv[1:])
