"""Write every built-in scenario as a TOML file under examples/ (paper/ and arm/).

python scripts/write_examples.py          # rewrite them
python scripts/write_examples.py --check  # exit 1 if a file differs from its built-in
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from avic.core.io import write_text  # noqa: E402
from avic.scenario import all_scenarios, dumps  # noqa: E402

HEADER = "# The built-in scenario {name!r} (`avic run {name}` runs the same); edit freely.\n"


def files() -> dict[Path, str]:
    out = {}
    for name, scn in all_scenarios().items():
        folder = "arm" if name.startswith("arm-") else "paper"
        out[ROOT / "examples" / folder / f"{name}.toml"] = HEADER.format(name=name) + dumps(scn)
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    stale = []
    for path, text in files().items():
        if args.check:
            if not path.exists() or path.read_text(encoding="utf-8") != text:
                stale.append(path)
        else:
            write_text(path, text)
    if stale:
        print("out of date (run python scripts/write_examples.py):", *map(str, stale), sep="\n  ")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
