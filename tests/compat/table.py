"""Fly every compatibility scenario against ArduCopter and quad-sitl; record and tabulate.

    python -m tests.compat.table --arducopter ARDUPILOT/build/sitl/bin/arducopter [NAME ...]

writes ArduCopter's results, and quad-sitl's for the record, to ``tests/compat/results.json``
and the table to ``docs/compatibility.md``. The ArduPilot tree's commit and version are read
from the tree the binary was built in. With NAMEs, only those scenarios are flown again and
the others keep their recorded results.
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from quad_sitl.testing import SitlError, start_arducopter, start_quad_sitl

from tests.compat.differences import DIFFERENCES
from tests.compat.scenarios import SCENARIOS

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results.json"
TABLE = HERE.parents[1] / "docs" / "compatibility.md"
SPEEDUP = 10
PX4_MARK = "\n# Compatibility with PX4\n"  # where tests/compat/px4.py's section begins


def fly(name: str, target: str, workdir: Path, binary: Path | None = None) -> dict:
    """One scenario against one vehicle; a failure is a result too ({"error": ...})."""
    sc = SCENARIOS[name]
    if target == "arducopter":
        v = start_arducopter(binary, workdir, {**sc.params, **sc.arducopter_params}, SPEEDUP)
    else:
        v = start_quad_sitl(workdir, {**sc.params, **sc.quad_params}, SPEEDUP)
    try:
        return json.loads(json.dumps(sc.run(v)))  # tuples as lists, as recorded
    except SitlError as e:
        return {"error": str(e).splitlines()[0][:200]}
    finally:
        v.close()


def compare(name: str, arducopter: dict, quad: dict,
            differences: dict = DIFFERENCES) -> tuple[list[str], list[str], list[str]]:  # fmt: skip
    """(keys the same, keys deliberately different, keys open) of one scenario; an open key
    is one ``differences`` (ArduCopter's by default) tracks as open, or does not name."""
    known = differences.get(name, {})
    same, diff, open_ = [], [], []
    for key in sorted(set(arducopter) | set(quad)):
        if arducopter.get(key) == quad.get(key):
            same.append(key)
        elif key in known and known[key][0] == "deliberate":
            diff.append(key)
        else:
            open_.append(key)
    return same, diff, open_


def unexplained(name: str, arducopter: dict, quad: dict) -> list[str]:
    """The keys that differ with no entry in DIFFERENCES."""
    _, _, open_ = compare(name, arducopter, quad)
    return [k for k in open_ if k not in DIFFERENCES.get(name, {})]


def tree_commit(binary: Path) -> tuple[str, str]:
    tree = binary.resolve().parents[3]
    commit = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip()  # fmt: skip
    version = ""
    version_h = tree / "ArduCopter" / "version.h"
    if version_h.exists():
        for line in version_h.read_text().splitlines():
            if "#define THISFIRMWARE" in line:
                version = line.split('"')[1]
    return commit, version


def cell(d: dict) -> str:
    """A result as one table cell: ``key: value`` pairs."""
    cells = [f"{k}: {json.dumps(v, ensure_ascii=False)}" for k, v in sorted(d.items())]
    return "<br>".join(cells).replace("|", "\\|")


def write_table(results: dict) -> str:
    meta = results["meta"]
    rows, totals = [], {"scenarios": 0, "same": 0, "deliberate": 0, "open": 0}
    for name, sc in SCENARIOS.items():
        r = results["scenarios"].get(name)
        if r is None:
            continue
        ac, qs = r["arducopter"], r["quad-sitl"]
        _, diff, open_ = compare(name, ac, qs)
        totals["scenarios"] += 1
        verdict = "same" if not diff and not open_ else ("open" if open_ else "deliberate")
        totals[verdict] += 1
        mine = "the same" if verdict == "same" else cell(qs)
        rows.append(f"| `{name}` | {sc.what} | {cell(ac)} | {mine} | **{verdict}** |")
        by_reason: dict[tuple[str, str], list[str]] = {}
        for key in diff + open_:
            by_reason.setdefault(DIFFERENCES.get(name, {}).get(key, ("open", "not yet "
                                 "explained")), []).append(key)  # fmt: skip
        for (kind, why), keys in by_reason.items():
            names = ", ".join(f"`{k}`" for k in keys)
            rows.append(f"| | {names} differ | | | **{kind}**: {why} |")
    head = f"""# Compatibility with ArduCopter

Each scenario below is one script (`tests/compat/scenarios.py`, on the public testing API
`quad_sitl.testing`) flown unchanged against ArduCopter's own SITL and against `quad-sitl run`,
over MAVLink on loopback, at a speed-up of {SPEEDUP}. A scenario's result is what a ground
station or a script acts on: modes, armed, the texts said and how often, landed state, system
status, heights to the metre. Where the two differ, the row below it says whether the
difference is deliberate and why.

Made {meta["date"]} with {meta["arducopter_version"]} SITL (`--model +`), ArduPilot commit
`{meta["arducopter_commit"]}`, on this project's development machine:
`python -m tests.compat.table --arducopter ARDUPILOT/build/sitl/bin/arducopter`.
CI flies the quad-sitl half (`tests/test_compat.py`) against the results recorded here
(`tests/compat/results.json`); the ArduCopter half runs where a binary is given
(`pytest tests/test_compat.py --arducopter BINARY`, or `QUAD_SITL_ARDUCOPTER`).

**{totals["scenarios"]} scenarios: {totals["same"]} the same, {totals["deliberate"]} with
deliberate differences, {totals["open"]} open.**

| scenario | what is flown | ArduCopter's result | quad-sitl's | verdict |
|---|---|---|---|---|
"""
    # The PX4 section after it is tests/compat/px4.py's: kept as it is.
    px4 = TABLE.read_text().partition(PX4_MARK)[1:] if TABLE.exists() else ("", "")
    TABLE.write_text(head + "\n".join(rows) + "\n" + FOOTER + "".join(px4))
    return f"{totals}"


FOOTER = """
## Reading the results

- `landed_state`: MAV_LANDED_STATE (1 on the ground, 2 in the air); `status`: HEARTBEAT's
  MAV_STATE (3 STANDBY, 4 ACTIVE, 5 CRITICAL); `charge_states`: BATTERY_STATUS.charge_state
  (1 OK, 2 LOW, 3 CRITICAL); a takeoff's result is MAV_RESULT (0 accepted).
- `texts` lists the failsafe texts said, in order, from the event on: one each is one event
  said once; the same text twice would be a repeat.
- Parameters list `[value set, wire type, value after reboot, wire type]` (MAV_PARAM_TYPE: 2
  INT8, 4 INT16, 6 INT32, 9 REAL32).
- Mission acks are MAV_MISSION_RESULT (0 accepted, 1 error, 2 unsupported frame).

## Deliberate differences outside the scenarios

- **POSITION_TARGET_LOCAL_NED goes out in every mode**, not in GUIDED alone: outside GUIDED it
  carries the shaped reference the paper's position loop tracks, which `quad-sitl plot`, the
  demo and the live view draw against the response
  (`tests/test_guided.py::test_outside_guided_the_position_target_is_the_shaped_reference`).
- **No radio but MAVLink**, **both clocks** for the link timeouts, **no SmartRTL**, and the
  texts ArduCopter does not send: [failsafes.md](failsafes.md#differences-from-arducopter).
- **Terrain frames** are refused (UNSUPPORTED_FRAME): there is no terrain database here.
- **Start-up.** ArduCopter sends nothing until it is up. quad-sitl heartbeats BOOT within a
  second (so a ground station sees it while numba loads or compiles), reads what clients
  send meanwhile, and handles it when its clock starts, except what is older than 5 s by
  then, which is dropped and said: the commands a client has long since retried or given up
  on do not run ([performance.md](performance.md#the-compiled-vehicle)).
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arducopter", required=True, type=Path, metavar="BINARY")
    ap.add_argument("names", nargs="*", help="only these scenarios")
    args = ap.parse_args(argv)
    names = args.names or list(SCENARIOS)
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        ap.error(f"no such scenario: {', '.join(unknown)}")
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"scenarios": {}}
    commit, version = tree_commit(args.arducopter)
    results["meta"] = {"date": datetime.date.today().isoformat(), "arducopter_commit": commit,
                       "arducopter_version": version}  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="compat-") as tmp:
        for name in names:
            r = {}
            for target in ("arducopter", "quad-sitl"):
                r[target] = fly(name, target, Path(tmp) / f"{name}-{target}", args.arducopter)
            results["scenarios"][name] = r
            same, diff, open_ = compare(name, r["arducopter"], r["quad-sitl"])
            print(f"{name}: same {same}, deliberate {diff}, open {open_}", flush=True)
            if open_:
                for key in open_:
                    print(f"    {key}: ArduCopter {r['arducopter'].get(key)!r}, "
                          f"quad-sitl {r['quad-sitl'].get(key)!r}")  # fmt: skip
            RESULTS.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    print(write_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
