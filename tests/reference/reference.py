#!/usr/bin/env python3
"""Stored reference numbers of small PD and DEM runs, so that an unintended physics change fails.

  reference.py check MPDEM CASE   run CASE's manifest, compare with tests/reference/CASE.json
  reference.py write MPDEM CASE   run it and (re)write tests/reference/CASE.json

CASE is `pd_plate_forces` (plate forces of a small PD grain at every load step of three loading
cases) or `dem_density` (relative density of a small die compaction at several axial stresses,
and after unloading). Each reference records its provenance: the manifest, the stage kind and
version, the task key, the code version the run reported, the source commit it was written
from, and the tolerance with its reason.

Tolerance, derived when the reference is written. Both stages give bitwise-identical numbers
for any thread count (DieCompaction.SameDataAtOneAndTwoThreads,
LpsKernel.ForcesAreBitwiseIdenticalForAnyThreadCount) and, for the DEM kernel, in every SIMD
variant (cli.simd_variants), so on one build nothing varies. What legitimately varies is the
last bits of the arithmetic when code is changed without changing the physics (a reordered sum,
another compiler): `write` measures its effect by running the manifest again with one input
scaled by 1 + 1e-12, and records the largest relative change as `rounding_spread`.
  - PD plate forces: the relaxation stops at a residual of 1e-4 of the force scale, so rounding
    moves the forces by about that much (measured: 4.5e-5 of the largest force). Tolerance: ten
    times the spread, at least 1e-3 of the task's largest force; a 5% change of the forces is
    far outside it.
  - DEM densities: a packing of 150 grains is chaotic; rounding moves the densities by up to
    0.4%, as much as a 5% change of the contact forces does (0.3%, measured with A and with
    hertz_scale x 1.05). No tolerance can tell them apart, so the comparison is exact: any
    change fails, and `rounding_spread` tells whether a difference is of the rounding size.
Every failure names the numbers. An intended change (physics, solver, arithmetic, a stage
version bump) is recorded by rewriting the reference with `write` and saying in the commit what
changed and why; the check names the stage version when it differs.
"""
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.dirname(os.path.dirname(HERE))

CASES = {
    "pd_plate_forces": {
        "stage": "pd",
        "perturb": ("pd", "max_strain"),
        "tolerance": "ten times the rounding spread, at least 1e-3",
        "manifest": {
            "pipeline": "reference-pd",
            "stages": {
                "pd": {
                    "kind": "pd.plate_confinement",
                    "params": {"nodes_across": 8, "steps": 6, "max_strain": 0.12},
                    "sweep": {"case": ["uniaxial", "triaxial", "ratio:0.5"]},
                }
            },
        },
    },
    "dem_density": {
        "stage": "dem",
        "perturb": ("packing", "fill_fraction"),
        "tolerance": "exact",
        "manifest": {
            "pipeline": "reference-dem",
            "stages": {
                "packing": {
                    "kind": "validate.packing",
                    "params": {"grains": 150, "aspect_ratio": 0.8, "fill_fraction": 0.45},
                },
                "dem": {
                    "kind": "validate.die_compaction",
                    "inputs": {"packing": "packing"},
                    "params": {"max_axial_stress_Pa": 20e6, "output_every": 10, "snapshots": 0,
                               "ram_speed_m_per_s": 1.0, "inertial_number_target": 5e-3},
                }
            },
        },
    },
}
DEM_STRESSES_PA = [1e6, 2.5e6, 5e6, 10e6, 15e6, 20e6]


def run(mpdem, *args, **kw):
    r = subprocess.run([mpdem, *args], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        sys.exit(f"reference: {' '.join(args)} exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    return r.stdout


def pd_numbers(datasets):
    """Plate forces (N) of every plate at every recorded step, with the step's strain."""
    forces = datasets["plate_force_N"]
    rows, cols = forces["dims"]
    return {"strain": datasets["strain"]["data"],
            "plate_force_N": [forces["data"][r * cols:(r + 1) * cols] for r in range(rows)]}


def dem_numbers(datasets):
    """Relative density where the loading first reaches each stress (linear between output
    rows), and after unloading."""
    stress = datasets["axial_stress_Pa"]["data"]
    density = datasets["relative_density"]["data"]
    phase = datasets["phase"]["data"]
    at = {}
    for level in DEM_STRESSES_PA:
        for k in range(1, len(stress)):
            if phase[k] != 0:
                break
            if stress[k] >= level > stress[k - 1]:
                w = (level - stress[k - 1]) / (stress[k] - stress[k - 1])
                at[f"{level:g}"] = density[k - 1] + w * (density[k] - density[k - 1])
                break
    return {"relative_density_at_axial_stress_Pa": at, "final_relative_density": density[-1]}


def compute(mpdem, case, perturbed=False):
    spec = CASES[case]
    doc = json.loads(json.dumps(spec["manifest"]))
    if perturbed:
        stage, param = spec["perturb"]
        doc["stages"][stage]["params"][param] *= 1 + 1e-12
    with tempfile.TemporaryDirectory(prefix="mpdem-reference-") as work:
        manifest = os.path.join(work, "m.json")
        with open(manifest, "w") as f:
            json.dump(doc, f)
        env = dict(os.environ, MPDEM_CACHE=os.path.join(work, "cache"))
        run(mpdem, "run", manifest, "-j", "2", "--threads-per-task", "1", "-q", env=env)
        with open(os.path.join(work, "m.lock.json")) as f:
            lock = json.load(f)
        tasks = {}
        for t in lock["tasks"]:
            if t["stage"] != spec["stage"]:
                continue
            shown = json.loads(run(mpdem, "show", t["key"], "--json", env=env))
            exported = json.loads(run(mpdem, "export", t["key"], "--format", "json", env=env))
            numbers = (pd_numbers if case == "pd_plate_forces" else dem_numbers)(exported["datasets"])
            tasks[t["label"]] = {"key": t["key"], "kind": shown["kind"], "version": shown["version"],
                                 "code_version": shown["provenance"].get("code_version", ""),
                                 "numbers": numbers}
    return tasks


def source_commit():
    try:
        head = subprocess.run(["git", "-C", SOURCE, "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        # Uncommitted changes of the code that computes (not of tests or documents).
        dirty = subprocess.run(["git", "-C", SOURCE, "status", "--porcelain", "--", "engine",
                                "calibrate", "validate", "app"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + (" with uncommitted changes to the code" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def leaves(tree, path=""):
    """(path, number) of every number in nested dicts and lists."""
    if isinstance(tree, dict):
        for k in sorted(tree):
            yield from leaves(tree[k], f"{path}.{k}")
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from leaves(v, f"{path}[{i}]")
    else:
        yield path, tree


def deviations(want, got, of):
    """(path, stored, now, relative deviation) of every number: relative to the number itself
    (of = "value") or to the task's largest magnitude (of = "task maximum")."""
    a, b = dict(leaves(want)), dict(leaves(got))
    scale = max((abs(v) for v in a.values() if isinstance(v, (int, float))), default=0.0)
    out = []
    for path in sorted(set(a) | set(b)):
        x, y = a.get(path), b.get(path)
        if not isinstance(x, (int, float)) or not isinstance(y, (int, float)):
            out.append((path, x, y, float("inf") if x != y else 0.0))
            continue
        ref = abs(x) if of == "value" else scale
        out.append((path, x, y, abs(y - x) / ref if ref > 0 else (0.0 if x == y else float("inf"))))
    return out


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("check", "write") or sys.argv[3] not in CASES:
        sys.exit(f"usage: {sys.argv[0]} check|write MPDEM {'|'.join(CASES)}")
    mode, mpdem, case = sys.argv[1:]
    stored_path = os.path.join(HERE, case + ".json")
    spec = CASES[case]
    of = "task maximum" if case == "pd_plate_forces" else "value"
    tasks = compute(os.path.abspath(mpdem), case)
    if mode == "write":
        perturbed = compute(os.path.abspath(mpdem), case, perturbed=True)
        spread = max(d for label in tasks
                     for *_, d in deviations(tasks[label]["numbers"], perturbed[label]["numbers"], of))
        stage, param = spec["perturb"]
        exact = spec["tolerance"] == "exact"
        doc = {"case": case, "manifest": spec["manifest"], "source_commit": source_commit(),
               "tolerance": {"relative": 0.0 if exact else max(10 * spread, 1e-3), "of": of,
                             "rounding_spread": spread,
                             "why": f"{spec['tolerance']}; rounding_spread: the largest relative change "
                                    f"{stage}.{param} x (1 + 1e-12) causes; thread count and SIMD "
                                    "variant change nothing (see tests/reference/reference.py)"},
               "regenerate": f"python3 tests/reference/reference.py write build/bin/mpdem {case}",
               "tasks": tasks}
        with open(stored_path, "w") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
        print(f"reference: wrote {os.path.relpath(stored_path, SOURCE)} ({len(tasks)} tasks)")
        return
    with open(stored_path) as f:
        stored = json.load(f)
    if stored["manifest"] != CASES[case]["manifest"]:
        sys.exit(f"reference: {case}: the stored manifest differs from the script's: regenerate")
    problems = []
    for label, want in stored["tasks"].items():
        now = tasks.get(label)
        if now is None:
            problems.append(f"{label}: no such task now")
            continue
        if now["version"] != want["version"]:
            problems.append(f"{label}: stage {want['kind']} version {want['version']} when stored, "
                            f"{now['version']} now: regenerate the reference and say why in the commit")
        tol = stored["tolerance"]["relative"]
        all_dev = deviations(want["numbers"], now["numbers"], stored["tolerance"]["of"])
        worst = max((d for *_, d in all_dev), default=0.0)
        print(f"{label}: largest relative deviation {worst:.3g} (tolerance {tol:.3g}, of the "
              f"{stored['tolerance']['of']})")
        diffs = [(p, a, b, d) for p, a, b, d in all_dev if d > tol]
        for path, a, b, d in diffs[:20]:
            problems.append(f"{label}{path}: stored {a}, now {b} (deviation {d:.3g} > {tol:.3g})")
        if len(diffs) > 20:
            problems.append(f"{label}: {len(diffs) - 20} more numbers beyond the tolerance")
        if diffs and now["key"] != want["key"]:
            problems.append(f"{label}: task key {want['key'][:12]} when stored, {now['key'][:12]} now "
                            "(parameters or their defaults changed)")
    if set(tasks) - set(stored["tasks"]):
        problems.append(f"tasks not in the reference: {sorted(set(tasks) - set(stored['tasks']))}")
    if problems:
        print(f"FAIL: {case} differs from tests/reference/{case}.json (stored from "
              f"{stored['source_commit']}; a rounding-level change moves these numbers by up to "
              f"{stored['tolerance']['rounding_spread']:.3g}):")
        for p in problems:
            print("  " + p)
        print(f"If the change is intended: {stored['regenerate']}")
        sys.exit(1)
    count = sum(1 for _ in stored["tasks"])
    print(f"ok: {case}: {count} tasks within the tolerance of the reference (stored from "
          f"{stored['source_commit']})")


if __name__ == "__main__":
    main()
