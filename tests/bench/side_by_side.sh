#!/usr/bin/env bash
# Side-by-side benchmarks of mpdem's kernels against the Debian `lammps` package, measured in
# the same run (issue 3 and 5: figures are reported as ratios against the peer measured now).
#
# Usage: tests/bench/side_by_side.sh MPDEM_EXE [--quick] [--json FILE]
#   PD : `mpdem bench pd` on the LAMMPS comparison lattice (cubic sphere, 4 169 nodes, δ = 3h,
#        ω = 1/|ξ|) at 1 and 2 threads vs `pair_style peri/lps` on 1 and 2 MPI ranks.
#   DEM: `mpdem bench dem` on a dense packing vs `pair_style gran/hertz/history` on the same
#        packing in the same die (tests/validate/lammps/run_bench.sh), 1/2 threads vs 1/2 ranks.
#   fit: `mpdem bench fit` (no peer; target < 1 s).
# --quick shortens the runs (fewer steps, 2 000 grains) so that the README test can run this
# script in seconds; the figures it prints are then noisier, never different in kind.
# Prints one markdown table; --json FILE also writes every raw measurement as JSON lines.
set -euo pipefail
exe=${1:?usage: side_by_side.sh MPDEM_EXE [--quick] [--json FILE]}
shift
quick=0
json_out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --json) json_out=${2:?--json needs a file}; shift ;;
    *) echo "side_by_side.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
command -v lmp > /dev/null || { echo "side_by_side.sh: the peer 'lmp' is missing: apt-get install lammps" >&2; exit 2; }
command -v mpirun > /dev/null || { echo "side_by_side.sh: 'mpirun' is missing: apt-get install openmpi-bin" >&2; exit 2; }
here=$(cd "$(dirname "$0")/.." && pwd)   # tests/
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mpirun_root=(mpirun --allow-run-as-root --oversubscribe)

if [ "$quick" = 1 ]; then pd_steps=3; lmp_steps=40; dem_grains=2000; dem_steps=40
else pd_steps=10; lmp_steps=200; dem_grains=10000; dem_steps=200; fi

# --- PD ---------------------------------------------------------------------------------------
for t in 1 2; do
  "$exe" bench pd --node-set cubic --nodes-across 20 --steps "$pd_steps" --threads "$t" --json \
    | python3 -c 'import json,sys; d=json.load(sys.stdin); d["kernel"]="pd"; print(json.dumps(d))' \
    >> "$work/raw.jsonl"
done
for np in 1 2; do
  (cd "$work" && "${mpirun_root[@]}" -np "$np" lmp -in "$here/calibrate/pd/lammps/in.peri_lps_sphere" \
     -var steps "$lmp_steps" -log "pd_lmp_$np.log" -screen none)
  python3 - "$work/pd_lmp_$np.log" "$lmp_steps" "$np" >> "$work/raw.jsonl" <<'PY'
import json, re, sys
log, steps, ranks = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
text = open(log).read()
loop, atoms = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for %d steps with (\d+) atoms" % steps, text)[-1]
loop, atoms = float(loop), int(atoms)
print(json.dumps({"kernel": "pd", "peer": "lammps peri/lps", "ranks": ranks, "nodes": atoms,
                  "ns_per_node_step": loop * 1e9 / (atoms * steps)}))
PY
done

# --- DEM --------------------------------------------------------------------------------------
bash "$here/validate/lammps/run_bench.sh" "$exe" "$dem_grains" "$dem_steps" \
  | python3 -c 'import json,sys
for line in sys.stdin:
    line=line.strip()
    if line.startswith("{"):
        d=json.loads(line); d["kernel"]="dem"; print(json.dumps(d))' >> "$work/raw.jsonl"

# --- fit --------------------------------------------------------------------------------------
"$exe" bench fit --json \
  | python3 -c 'import json,sys; d=json.load(sys.stdin); d["kernel"]="fit"; print(json.dumps(d))' \
  >> "$work/raw.jsonl"

[ -z "$json_out" ] || cp "$work/raw.jsonl" "$json_out"

# --- table ------------------------------------------------------------------------------------
python3 - "$work/raw.jsonl" "$(uptime)" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def pick(kernel, peer, n):
    for r in rows:
        if r["kernel"] != kernel:
            continue
        if peer and "peer" in r and r["ranks"] == n:
            return r
        if not peer and "peer" not in r and r.get("threads") == n:
            return r
    raise SystemExit("side_by_side.sh: missing measurement %s %s %d" % (kernel, peer, n))
print("| kernel | mpdem | LAMMPS | mpdem faster by |")
print("|---|---|---|---|")
for n in (1, 2):
    m, l = pick("pd", False, n), pick("pd", True, n)
    print("| PD, %d nodes, %d thread(s) / rank(s) | %.0f ns/node-step (%.2f ns/bond, %d B/bond) | %.0f ns/node-step | %.2f× |"
          % (m["nodes"], n, m["ns_per_node_step"], m["ns_per_bond_update"], m["bytes_per_bond"],
             l["ns_per_node_step"], l["ns_per_node_step"] / m["ns_per_node_step"]))
for n in (1, 2):
    m, l = pick("dem", False, n), pick("dem", True, n)
    mem = l.get("max_rank_memory_MB")
    print("| DEM, %d grains (coordination %.2f), %d thread(s) / rank(s) | %.0f ns/particle-step, %.0f B/grain | %.0f ns/particle-step%s | %.2f× |"
          % (m["grains"], m["coordination"], n, m["ns_per_particle_step"], m["array_bytes_per_grain"],
             l["ns_per_particle_step"], (", %.0f B/grain" % (mem * 1e6 * n / l["grains"])) if mem else "",
             l["ns_per_particle_step"] / m["ns_per_particle_step"]))
f = [r for r in rows if r["kernel"] == "fit"][0]
print("| fit, %d parameters, %d residuals incl. covariance | %.2f s | — | target < %.0f s |"
      % (f["free_parameters"], f["residuals"], f["seconds_per_fit"], f["target_seconds"]))
print()
print("load while measuring:", sys.argv[2].strip())
PY
