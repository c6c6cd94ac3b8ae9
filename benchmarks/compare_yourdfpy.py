"""The book's description reader beside yourdfpy, a maintained URDF library: would a general
library serve the book better than its own reader?

Reads the desk arm (``ffksm_lite.robot.desk_arm``, expanded from its xacro) with both, compares every
link's forward kinematics at random poses, then gives both the same broken descriptions and
records what each does. yourdfpy is not a dependency of the book (it pulls trimesh's optional
extras); install it into the environment to run this: ``./dev run pip install yourdfpy lxml``.

    ./dev run python benchmarks/compare_yourdfpy.py   # prints, writes benchmarks/results/yourdfpy_comparison.json
"""

from __future__ import annotations

import io
import json
import logging
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from ffksm_lite.files import atomic_write_json
from ffksm_lite.provenance import machine_info
from ffksm_lite.robot.description import DescriptionOptions, load_description
from ffksm_lite.robot.desk_arm import PACKAGE_NAME, write_desk_arm_package
from ffksm_lite.robot.urdf import RobotDescriptionError, parse_urdf

OUT = Path(__file__).resolve().parent / "results" / "yourdfpy_comparison.json"


def _broken(text: str) -> dict[str, str]:
    return {
        "a mesh file that does not exist": text.replace("base.stl", "base_missing.stl"),
        "a floating joint": text.replace('type="continuous"', 'type="floating"'),
        "a revolute joint without limits": re.sub(r"<limit [^>]*/>", "", text, count=1),
        "the file cut in half": text[: len(text) // 2],
        "a joint naming a link that does not exist": text.replace('<child link="turntable"/>', '<child link="turntabel"/>'),
    }


def main() -> int:
    try:
        import yourdfpy
    except ImportError:
        print("yourdfpy is not installed: ./dev run pip install yourdfpy lxml", file=sys.stderr)
        return 1
    work = Path(tempfile.mkdtemp(prefix="ffksm_yourdfpy_"))
    xacro = write_desk_arm_package(work)
    ours = load_description(xacro, DescriptionOptions(paint="keep"))
    pkg = str(xacro.parent.parent)
    expanded = work / "expanded.urdf"
    expanded.write_text(ours.expanded_urdf)

    def handler(fname: str) -> str:
        return fname.replace(f"package://{PACKAGE_NAME}", pkg)

    theirs = yourdfpy.URDF.load(str(expanded), filename_handler=handler, load_meshes=False)
    rng = np.random.default_rng(0)
    worst = 0.0
    for q in rng.uniform(-1.4, 1.4, (20, 4)):
        cfg = {n: 0.0 for n in theirs.actuated_joint_names} | dict(zip(ours.joint_names, q, strict=True))
        theirs.update_cfg(cfg)
        for link, T in ours.link_poses(q).items():
            worst = max(worst, float(np.abs(theirs.get_transform(link, theirs.base_link) - T).max()))
    cases = {}
    for name, text in _broken(ours.expanded_urdf).items():
        bad = work / "bad.urdf"
        bad.write_text(text.replace(f"package://{PACKAGE_NAME}", pkg))
        buf = io.StringIO()
        h = logging.StreamHandler(buf)
        logging.getLogger().addHandler(h)
        try:
            u = yourdfpy.URDF.load(str(bad), load_meshes=True)
            them = f"loaded, validate() = {u.validate()}"
        except Exception as exc:
            them = f"{type(exc).__name__}: {str(exc)[:160]}"
        finally:
            logging.getLogger().removeHandler(h)
        try:
            load_description(bad)
            book = "loaded"
        except RobotDescriptionError as exc:
            book = exc.reason
        cases[name] = {"yourdfpy": them, "yourdfpy_logged": buf.getvalue().strip()[:300], "book": book}
    parse_urdf(ours.urdf_text)  # the strict arm the book makes of it reads back
    out = {
        "yourdfpy_version": getattr(yourdfpy, "__version__", "unknown"),
        "fk_largest_difference": worst,
        "fk_poses": 20,
        "broken": cases,
        "machine": machine_info(),
    }
    print(json.dumps(out, indent=1))
    atomic_write_json(OUT, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
