"""Print the include directories of the cmeel wheels (pin, cmeel-eigen, cmeel-boost) found on
this interpreter's path, ';'-separated for CMake; exit 1 if one is missing."""

import sys
from pathlib import Path

NEEDED = {"pinocchio": "pinocchio/multibody.hpp", "eigen": "eigen3/Eigen/Core",
          "boost": "boost/variant.hpp"}
found: dict[str, Path] = {}
for entry in sys.path:
    inc = Path(entry) / "cmeel.prefix" / "include"
    for name, probe in NEEDED.items():
        if name not in found and (inc / probe).exists():
            found[name] = inc
missing = sorted(set(NEEDED) - set(found))
if missing:
    print(f"missing headers: {', '.join(missing)}", file=sys.stderr)
    sys.exit(1)
dirs = []
for inc in (found["pinocchio"], found["eigen"] / "eigen3", found["boost"]):
    if str(inc) not in dirs:
        dirs.append(str(inc))
print(";".join(dirs))
