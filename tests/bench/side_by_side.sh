#!/usr/bin/env bash
# Side-by-side benchmarks of mpdem's kernels against the Debian `lammps` package, measured in
# the same run: figures are reported as ratios against the peer measured now
# (docs/performance.md).
#
# Usage: tests/bench/side_by_side.sh MPDEM_EXE [--quick] [--rounds N] [--json FILE]
#   PD : `mpdem bench pd` on the LAMMPS comparison lattice (cubic sphere, 4 169 nodes, δ = 3h,
#        ω = 1/|ξ|) at 1 and 2 threads vs `pair_style peri/lps` on 1 and 2 MPI ranks.
#   DEM: `mpdem bench dem` on a dense packing vs `pair_style gran/hertz/history` on the same
#        packing in the same die (tests/validate/lammps/run_bench.sh), 1/2 threads vs 1/2 ranks.
#   fit: `mpdem bench fit` (no peer; target < 1 s).
# --quick shortens the runs (fewer steps, 2 000 grains) so that the README test can run this
# script in seconds; the figures it prints are then noisier, never different in kind.
# --rounds N repeats the DEM comparison N times, mpdem and LAMMPS back to back in each round
# (default 6, 1 with --quick): on a shared VM identical runs scatter by up to 30%, so the table
# gives the median and the range over the rounds, and the median of the per-round ratios.
# Both codes run on the same cores (tests/validate/lammps/run_bench.sh): one thread and one
# rank on the same CPU, round r on CPU (r - 1) mod nproc, so that every core is measured;
# two threads bound one per core as mpirun binds two ranks. The table adds the one-thread
# ratio per core with what the core delivered (`core.vector_fma_ns`, engine/src/core_probe.cpp).
# On a CPU with AVX-512 the DEM rounds also run the AVX2 variant (MPDEM_SIMD=avx2) beside the
# same LAMMPS runs, and the table has its rows too.
# Prints one markdown table; --json FILE also writes every raw measurement as JSON lines.
set -euo pipefail
exe=${1:?usage: side_by_side.sh MPDEM_EXE [--quick] [--rounds N] [--json FILE]}
shift
quick=0
json_out=""
rounds=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --rounds)
      rounds=${2:?--rounds needs a number}
      case "$rounds" in ''|*[!0-9]*|0) echo "side_by_side.sh: --rounds needs a positive integer, got '$rounds'" >&2; exit 2 ;; esac
      shift ;;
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
source "$here/bench/pinning.sh"  # on_cores, mpirun_on_cores

# tag FILE KEY=VALUE...: FILE's JSON (one document, or one per line) into raw.jsonl with the
# keys added (numbers as numbers). Run after a measurement, never beside it: python3 behind a pyenv shim takes ~0.4 s
# of CPU to start, which slowed the run beside it by ~25% (two-thread runs by ~60%).
tag() {
  python3 - "$@" >> "$work/raw.jsonl" <<'PY'
import json, sys
extra = {k: (int(v) if v.isdigit() else v) for k, v in (a.split("=", 1) for a in sys.argv[2:])}
text = open(sys.argv[1]).read()
try:
    docs = [json.loads(text)]
except json.JSONDecodeError:
    docs = [json.loads(l) for l in text.splitlines() if l.strip().startswith("{")]
for d in docs:
    d.update(extra); print(json.dumps(d))
PY
}

if [ "$quick" = 1 ]; then pd_steps=3; lmp_steps=40; dem_grains=2000; dem_steps=40; : "${rounds:=1}"
else pd_steps=10; lmp_steps=200; dem_grains=10000; dem_steps=200; : "${rounds:=6}"; fi

# --- PD ---------------------------------------------------------------------------------------
ncpu=$(nproc)
# PD: one thread and one rank on CPU 0, two bound one per core (as the DEM rounds).
for t in 1 2; do
  on_cores "$t" 0 "$exe" bench pd --node-set cubic --nodes-across 20 --steps "$pd_steps" \
    --threads "$t" --json > "$work/pd_$t.json"
  tag "$work/pd_$t.json" kernel=pd
done
for np in 1 2; do
  (cd "$work" && mpirun_on_cores "$np" 0 lmp -in "$here/calibrate/pd/lammps/in.peri_lps_sphere" \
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
for round in $(seq 1 "$rounds"); do
  cpu=$(( (round - 1) % ncpu ))
  bash "$here/validate/lammps/run_bench.sh" "$exe" "$dem_grains" "$dem_steps" "$cpu" \
    > "$work/dem_$round.jsonl"
  tag "$work/dem_$round.jsonl" kernel=dem round="$round" round_cpu="$cpu"
done

# --- fit --------------------------------------------------------------------------------------
"$exe" bench fit --json > "$work/fit.json"
tag "$work/fit.json" kernel=fit

[ -z "$json_out" ] || cp "$work/raw.jsonl" "$json_out"

# --- table ------------------------------------------------------------------------------------
python3 - "$work/raw.jsonl" "$(uptime)" <<'PY'
import json, statistics, sys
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
# Where the figures come from: the kind of CPU and the SIMD variant of each kernel.
for kernel in ("pd", "dem"):
    r = next((r for r in rows if r["kernel"] == kernel and "peer" not in r), None)
    if r is not None:
        print("%s kernel: %s, SIMD variant %s" % (kernel.upper(), r.get("cpu_kind", "unknown CPU"),
                                                  r.get("simd_variant", "unknown")))
print()
print("| kernel | mpdem | LAMMPS | mpdem faster by |")
print("|---|---|---|---|")
for n in (1, 2):
    m, l = pick("pd", False, n), pick("pd", True, n)
    print("| PD, %d nodes, %d thread(s) / rank(s) | %.0f ns/node-step (%.2f ns/bond, %d B/bond) | %.0f ns/node-step | %.2f× |"
          % (m["nodes"], n, m["ns_per_node_step"], m["ns_per_bond_update"], m["bytes_per_bond"],
             l["ns_per_node_step"], l["ns_per_node_step"] / m["ns_per_node_step"]))
def spread(values, fmt):
    # median, and the range when there is more than one round
    v = sorted(values)
    med = statistics.median(v)
    return fmt % med if len(v) == 1 else (fmt + " (%s–%s)") % (med, fmt % v[0], fmt % v[-1])
variants = []  # the DEM's SIMD variants measured: the default first, then MPDEM_SIMD=avx2 if run
for r in rows:
    if r["kernel"] == "dem" and "peer" not in r and r.get("simd_variant") not in variants:
        variants.append(r.get("simd_variant"))
def dem_rounds(n, variant=None):
    # mpdem's (of one SIMD variant, the default's if None) and LAMMPS's DEM measurements at n
    # threads / ranks, by round
    variant = variant or variants[0]
    dem = [r for r in rows if r["kernel"] == "dem"]
    return ({r["round"]: r for r in dem if "peer" not in r and r.get("threads") == n and r.get("simd_variant") == variant},
            {r["round"]: r for r in dem if "peer" in r and r["ranks"] == n})
for variant in variants:
    for n in (1, 2):
        ours, peer = dem_rounds(n, variant)
        rounds = sorted(set(ours) & set(peer))
        if not rounds:
            raise SystemExit("side_by_side.sh: missing DEM measurement at %d thread(s) / rank(s)" % n)
        m, l = ours[rounds[0]], peer[rounds[0]]
        mem = l.get("max_rank_memory_MB")
        ratios = [peer[k]["ns_per_particle_step"] / ours[k]["ns_per_particle_step"] for k in rounds]
        print("| DEM%s, %d grains (coordination %.2f), %d thread(s) / rank(s), %d round(s) | %s ns/particle-step, %.0f B/grain | %s ns/particle-step%s | %s× |"
              % ("" if variant == variants[0] else " (SIMD variant %s)" % variant,
                 m["grains"], m["coordination"], n, len(rounds),
                 spread([ours[k]["ns_per_particle_step"] for k in rounds], "%.0f"), m["array_bytes_per_grain"],
                 spread([peer[k]["ns_per_particle_step"] for k in rounds], "%.0f"),
                 (", %.0f B/grain" % (mem * 1e6 * n / l["grains"])) if mem else "",
                 spread(ratios, "%.2f")))
# One thread per core: the rounds on each CPU, the ratio there and what the core delivered.
ours1, peer1 = dem_rounds(1)
per_core = []
for cpu in sorted({r["round_cpu"] for r in ours1.values()}):
    ks = [k for k in sorted(set(ours1) & set(peer1)) if ours1[k]["round_cpu"] == cpu]
    if not ks:
        continue
    fma = [ours1[k]["core"]["vector_fma_ns"] for k in ks if ours1[k]["core"].get("vector_fma_ns")]
    per_core.append("CPU %d: %d round(s), mpdem %s ns, LAMMPS %s ns, ratio %s%s" % (
        cpu, len(ks), spread([ours1[k]["ns_per_particle_step"] for k in ks], "%.0f"),
        spread([peer1[k]["ns_per_particle_step"] for k in ks], "%.0f"),
        spread([peer1[k]["ns_per_particle_step"] / ours1[k]["ns_per_particle_step"] for k in ks], "%.2f"),
        (", 256-bit FMA every %s ns" % spread(fma, "%.3f")) if fma else ""))
f = [r for r in rows if r["kernel"] == "fit"][0]
print("| fit, %d parameters, %d residuals incl. covariance | %.2f s | — | target < %.0f s |"
      % (f["free_parameters"], f["residuals"], f["seconds_per_fit"], f["target_seconds"]))
print()
print("DEM, one thread and one rank on the same CPU, by CPU: " + "; ".join(per_core) + ".")
print()
print("load while measuring:", sys.argv[2].strip())
PY
