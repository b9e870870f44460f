"""Write constraints.txt: the installed versions of fricjax[dev]'s dependency closure.

Run after the whole suite passed with an upgrade (`pip install -U -e ".[dev]"`, then
`python -m pytest`): `python .ci/constraints.py > constraints.txt`. README's install and .ci/run
install with `-c constraints.txt`, so a fresh machine gets the versions that passed.
"""

import importlib.metadata as md

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

EXTRAS = {"dev", "test", "bench", "interop"}
SKIP = {"fricjax", "setuptools", "pip", "wheel"}  # the project itself and the build tools


def closure() -> list[str]:
    seen: set[str] = set()
    todo = [("fricjax", EXTRAS)]
    while todo:
        name, extras = todo.pop()
        try:
            requires = md.distribution(name).requires or []
        except md.PackageNotFoundError:
            continue
        for line in requires:
            req = Requirement(line)
            if req.marker is not None and not any(
                req.marker.evaluate({"extra": e}) for e in extras | {""}
            ):
                continue
            n = canonicalize_name(req.name)
            if n == "fricjax":
                todo.append((n, set(req.extras)))
            elif n not in seen:
                seen.add(n)
                todo.append((n, set(req.extras)))
    return sorted(seen - SKIP)


if __name__ == "__main__":
    print("# Tested versions of fricjax[dev]'s dependencies (written by .ci/constraints.py).")
    for n in closure():
        try:
            print(f"{n}=={md.version(n)}")
        except md.PackageNotFoundError:
            pass
