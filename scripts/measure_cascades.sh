#!/usr/bin/env bash
# Issue 11's acceptance measurement: a 3-cascade 32³ configuration (`--grid 32 --cascades 3`,
# the default merged far field; also without it, `--cascade-merge off`, without the finest footprint's planes,
# `--cascade-planes off`, and with 128/256/512
# directions, nominal size only) against the single fitted 64³ grid (`--grid 64`) on Sponza, the conference room (both from
# ../shared/scenes, skipped with a message when absent) and this project's long room
# (scenes/long_room_spot.json, a camera inside a 40 m hall); SCENES=yard adds this project's
# yard (scenes/yard_spot.json: a 2 m booth in a 48 m walled yard, what cascades are for).
#
# Per scene and configuration:
#   - image space: `lpv render` + `lpv compare` against a path-traced reference (2048 spp,
#     cached in out/cascades/ref_NAME/), at the nominal size and at neighbouring sizes, because
#     the image error depends strongly on the exact grid alignment
#     (cascades: --grid 30 31 32 33 34; single: --grid 60 62 63 64 66);
#   - grid space: `lpv oracle --rays 1024` at the same placement and flags, then
#     `lpv compare-grids GRID ORACLE` (all cascades pooled, plus per-cascade figures and
#     the owned cells: each cascade's cells outside the next finer one),
#     at the nominal sizes (SIZES in GRID_SPACE=all: at every size);
#   - frame time: `lpv grid --repeat 3`, the median total of the 3 warm frames
#     (grid.json stats.timings_ms.total), nominal sizes (TIME_ALL=1: every size), TIME_TRIALS
#     separate runs (default 3; the table gives their median and range, and the load average
#     seen before each, since the 2-core machine is shared).
# Writes everything under out/cascades/ and the summary table out/cascades/table.md.
# A step whose output already exists is not re-run (FORCE=1 re-runs everything).
#
# Environment: LPV (binary, default target/release/lpv; not built by this script),
# SPP (reference samples, default 2048), RAYS (oracle rays per cell, default 1024),
# SCENES (space-separated subset of: sponza conference long_room yard; default the first three).
# Needs jq and python3 (not installed by scripts/setup.sh; CI does not run this script).
set -euo pipefail
cd "$(dirname "$0")/.."
LPV=${LPV:-target/release/lpv}
OUT=out/cascades
SPP=${SPP:-2048}
RAYS=${RAYS:-1024}
FORCE=${FORCE:-0}
TIME_ALL=${TIME_ALL:-0}
TIME_TRIALS=${TIME_TRIALS:-3}
GRID_SPACE=${GRID_SPACE:-nominal}
SCENES=${SCENES:-sponza conference long_room}
mkdir -p "$OUT"
[ -x "$LPV" ] || { echo "measure_cascades: no executable LPV=$LPV (build it or set LPV)" >&2; exit 1; }
start=$(date +%s)

scene_path() {
    case $1 in
        sponza) echo ../shared/scenes/dabrovic_sponza_spot.json ;;
        conference) echo ../shared/scenes/conference_spot.json ;;
        long_room) echo scenes/long_room_spot.json ;;
        yard) echo scenes/yard_spot.json ;;
        *) echo "measure_cascades: unknown scene $1" >&2; return 1 ;;
    esac
}

# Configurations: LABEL|FLAGS-WITHOUT-GRID|NOMINAL|NEIGHBOURING SIZES|ORACLE (the label
# whose placement, and so oracle, it shares: `lpv oracle` takes the placement flags only)
CONFIGS=(
    "c3|--cascades 3|32|30 31 32 33 34|c3"
    "c3p|--cascades 3 --cascade-merge off|32|30 31 32 33 34|c3"
    "c3f|--cascades 3 --cascade-planes off|32|30 31 32 33 34|c3"
    "c3w|--cascades 3 --cascade-directions 128,256,512|32|32|c3"
    "s||64|60 62 63 64 66|s"
)

need() { [ "$FORCE" = 1 ] || [ ! -s "$1" ]; }

run_logged() { # LOG CMD...: runs CMD with its output in LOG; on failure shows the log and fails
    local log=$1; shift
    if ! "$@" > "$log" 2>&1; then
        echo "measure_cascades: FAILED: $* (log $log):" >&2
        tail -20 "$log" >&2
        return 1
    fi
}

reference() { # NAME SCENE
    local name=$1 scene=$2 dir="$OUT/ref_$1"
    if [ "$FORCE" != 1 ] && grep -qs "\"spp\": $SPP," "$dir/reference.json"; then return; fi
    # Sponza's 2048-spp reference was already computed by the cascade work in out/casc/.
    if [ "$name" = sponza ] && [ "$FORCE" != 1 ] && grep -qs "\"spp\": $SPP," out/casc/ref_sponza/reference.json; then
        mkdir -p "$dir"
        cp out/casc/ref_sponza/reference.{exr,json,png} "$dir/"
        echo "measure_cascades: $name: reference copied from out/casc/ref_sponza"
        return
    fi
    mkdir -p "$dir"
    echo "measure_cascades: $name: reference at $SPP spp"
    run_logged "$OUT/ref_$name.log" "$LPV" reference "$scene" --spp "$SPP" --out "$dir"
}

timed_sizes() { # NOMINAL SIZES: the sizes whose frames are timed (and whose grids are kept)
    if [ "$TIME_ALL" = 1 ] || [ "$GRID_SPACE" = all ]; then echo "$2"; else echo "$1"; fi
}

measure_scene() { # NAME SCENE
    local name=$1 scene=$2 dir="$OUT/$1" row label flags nominal sizes olabel n d t
    mkdir -p "$dir"
    reference "$name" "$scene"
    # image space
    for row in "${CONFIGS[@]}"; do
        IFS='|' read -r label flags nominal sizes olabel <<< "$row"
        for n in $sizes; do
            d="$dir/render_${label}_$n"
            if need "$d/compare.json"; then
                mkdir -p "$d"
                # shellcheck disable=SC2086
                run_logged "$d/render.log" "$LPV" render "$scene" --out "$d" --grid "$n" $flags
                "$LPV" compare "$d/indirect.exr" "$OUT/ref_$name/reference.exr" --json > "$d/compare.json"
            fi
            echo "measure_cascades: $name $label --grid $n: image $(jq -c '{relative_l2, energy_ratio}' "$d/compare.json")"
        done
    done
    # frame time: trials outermost, so that the configurations see the same machine load;
    # trial 1's grid is the one compared with the oracle below
    for t in $(seq 1 "$TIME_TRIALS"); do
        for row in "${CONFIGS[@]}"; do
            IFS='|' read -r label flags nominal sizes olabel <<< "$row"
            for n in $(timed_sizes "$nominal" "$sizes"); do
                d="$dir/grid_${label}_$n"; [ "$t" = 1 ] || d="${d}_t$t"
                if need "$d/grid.json"; then
                    mkdir -p "$d"
                    cut -d' ' -f1-3 /proc/loadavg > "$d/loadavg.txt"
                    # shellcheck disable=SC2086
                    run_logged "$d/grid.log" "$LPV" grid "$scene" --out "$d" --grid "$n" $flags --repeat 3
                fi
                echo "measure_cascades: $name $label --grid $n: frame, trial $t (median of 3 warm): $(jq '.stats.timings_ms.total' "$d/grid.json") ms"
            done
        done
    done
    # grid space
    for row in "${CONFIGS[@]}"; do
        IFS='|' read -r label flags nominal sizes olabel <<< "$row"
        for n in $sizes; do
            [ "$n" = "$nominal" ] || [ "$GRID_SPACE" = all ] || continue
            d="$dir/oracle_${olabel}_$n"
            if need "$d/grid.json"; then
                mkdir -p "$d"
                # The configuration with the oracle's label has only placement flags.
                oflags=$(for r in "${CONFIGS[@]}"; do IFS='|' read -r l f _ <<< "$r"; [ "$l" = "$olabel" ] && echo "$f"; done)
                # shellcheck disable=SC2086
                run_logged "$d/oracle.log" "$LPV" oracle "$scene" --out "$d" --grid "$n" $oflags --rays "$RAYS"
            fi
            if need "$dir/grid_${label}_$n/compare_grids.json"; then
                "$LPV" compare-grids "$dir/grid_${label}_$n" "$d" --json \
                    --png "$dir/grid_${label}_$n/compare_grids.png" > "$dir/grid_${label}_$n/compare_grids.json"
            fi
            echo "measure_cascades: $name $label --grid $n: grid space $(jq -c '{relative_l2, energy_ratio, cascade_relative_l2, owned_relative_l2}' "$dir/grid_${label}_$n/compare_grids.json")"
        done
    done
}

measured=()
for name in $SCENES; do
    scene=$(scene_path "$name")
    if [ ! -f "$scene" ]; then
        echo "measure_cascades: $name: $scene is absent, skipped"
        continue
    fi
    measure_scene "$name" "$scene"
    measured+=("$name")
done

# The table: one row per scene and configuration.
python3 - "$OUT" "$LPV" "$TIME_TRIALS" "$SPP" "$RAYS" "${measured[@]}" <<'EOF'
import json, os, statistics, sys, datetime, platform
out, lpv, trials_n, spp, rays, scenes = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5], sys.argv[6:]
configs = [("c3", "`--grid N --cascades 3` (merged far field, 128/128/512 directions)", 32, [30, 31, 32, 33, 34]),
           ("c3p", "`--grid N --cascades 3 --cascade-merge off` (128 directions each)", 32, [30, 31, 32, 33, 34]),
           ("c3f", "`--grid N --cascades 3 --cascade-planes off` (no planes in the finest footprint)", 32, [30, 31, 32, 33, 34]),
           ("c3w", "`--grid N --cascades 3 --cascade-directions 128,256,512`", 32, [32]),
           ("s", "`--grid N` (single)", 64, [60, 62, 63, 64, 66])]
def load(p):
    with open(p) as f: return json.load(f)
lines = []
lines.append("Issue 11: 3 cascades of 32³ (3 ways) vs the single fitted 64³ grid (gather, other flags default). "
             f"Binary `{lpv}`, {datetime.date.today()}, {os.cpu_count()} CPU threads ({platform.node()}). "
             f"Image: relative L2 / energy ratio of `lpv render`'s indirect.exr against the {spp}-spp path-traced "
             "reference at the nominal N; mean ± sample std dev [min, max] of the relative L2 over the neighbouring N. "
             f"Grid space: `lpv compare-grids` against `lpv oracle --rays {rays}` at the same placement, all cascades "
             "pooled (per cascade, innermost first; owned cells: each cascade's cells outside the next finer one, the cells a reader uses). "
             f"Frame: total of `lpv grid --repeat 3` (the median of its 3 warm frames) at the nominal N; the median of {trials_n} such runs "
             "[min, max], with the 1-minute load average before each run (the machine is shared: other jobs inflate and scatter the times); "
             "ms / 64³ ms is the ratio of those medians, with its range over the trials paired in order (trials interleave the configurations). "
             "Default directions per cell scale with N (4 per cell of the longest axis: 128 at 32, 256 at 64). "
             "Verdicts below: issue 11's (a) cascades more accurate than the 64³ grid, (b) cascades at most 1/3 of its frame time.")
lines.append("")
lines.append("| scene | configuration | nominal N | image rel L2 / energy (nominal) | image rel L2 over N (mean ± std [min, max]) | grid-space rel L2 / energy (pooled) | grid-space rel L2 per cascade | grid-space rel L2 / energy, owned cells | frame ms: median [min, max] (load) | ms / 64³ ms: ratio of medians [range of paired trials] |")
lines.append("|---|---|---|---|---|---|---|---|---|---|")
verdicts = []
for sc in scenes:
    res = {}
    for label, desc, nom, sizes in configs:
        r = {}
        errs = {}
        for n in sizes:
            p = f"{out}/{sc}/render_{label}_{n}/compare.json"
            if os.path.exists(p): errs[n] = load(p)
        r["errs"] = errs
        trials, loads = [], []
        for t in range(1, trials_n + 1):
            gd = f"{out}/{sc}/grid_{label}_{nom}" + ("" if t == 1 else f"_t{t}")
            if os.path.exists(f"{gd}/grid.json"):
                trials.append(load(f"{gd}/grid.json")["stats"]["timings_ms"]["total"])
                if os.path.exists(f"{gd}/loadavg.txt"):
                    loads.append(open(f"{gd}/loadavg.txt").read().split()[0])
        r["trials"], r["loads"] = trials, loads
        r["ms"] = statistics.median(trials) if trials else None
        cp = f"{out}/{sc}/grid_{label}_{nom}/compare_grids.json"
        r["cg"] = load(cp) if os.path.exists(cp) else None
        res[label] = (r, desc, nom, sizes)
    base_ms = res["s"][0]["ms"]
    for label, _, _, _ in configs:
        r, desc, nom, sizes = res[label]
        e = r["errs"]
        nomtxt = f"{e[nom]['relative_l2']:.3f} / {e[nom]['energy_ratio']:.3f}" if nom in e else "–"
        v = [e[n]["relative_l2"] for n in sizes if n in e]
        if len(v) >= 2:
            spread = f"{statistics.mean(v):.3f} ± {statistics.stdev(v):.3f} [{min(v):.3f}, {max(v):.3f}] (N = {', '.join(str(n) for n in sizes if n in e)})"
        else:
            spread = "–"
        cg = r["cg"]
        cgtxt = f"{cg['relative_l2']:.3f} / {cg['energy_ratio']:.3f}" if cg else "–"
        per = ", ".join(f"{x:.3f}" for x in cg.get("cascade_relative_l2", [])) if cg else "–"
        own = f"{cg['owned_relative_l2']:.3f} / {cg['owned_energy_ratio']:.3f}" if cg and cg.get("owned_relative_l2") is not None else "–"
        ms = (f"{r['ms']:.1f} [{min(r['trials']):.1f}, {max(r['trials']):.1f}] (load {', '.join(r['loads']) or '?'})"
              if r["ms"] is not None else "–")
        bt = res["s"][0]["trials"]
        pairs = [a / b for a, b in zip(r["trials"], bt)]
        ratio = (f"{r['ms'] / base_ms:.2f} [{min(pairs):.2f}, {max(pairs):.2f}]"
                 if r["ms"] is not None and base_ms and pairs else "–")
        lines.append(f"| {sc} | {desc} | {nom} | {nomtxt} | {spread} | {cgtxt} | {per} | {own} | {ms} | {ratio} |")
    s = res["s"][0]
    def mean_err(r, sizes):
        v = [r["errs"][n]["relative_l2"] for n in sizes if n in r["errs"]]
        return statistics.mean(v) if len(v) >= 2 else None
    for label, _, _, _ in configs[:-1]:
        c = res[label][0]
        try:
            a_nom = c["errs"][32]["relative_l2"] < s["errs"][64]["relative_l2"]
        except KeyError:
            a_nom = None
        mc, ms_ = mean_err(c, res[label][3]), mean_err(s, res["s"][3])
        a_mean = (mc < ms_) if mc is not None and ms_ is not None else None
        a_grid = (c["cg"]["relative_l2"] < s["cg"]["relative_l2"]) if c["cg"] and s["cg"] else None
        a_own = (c["cg"]["owned_relative_l2"] < s["cg"]["owned_relative_l2"]) if c["cg"] and s["cg"] and c["cg"].get("owned_relative_l2") is not None and s["cg"].get("owned_relative_l2") is not None else None
        b = (c["ms"] <= base_ms / 3) if c["ms"] is not None and base_ms else None
        yn = lambda x: "–" if x is None else ("yes" if x else "**no**")
        verdicts.append(f"| {sc} | {label} | {yn(a_nom)} | {yn(a_mean)} | {yn(a_grid)} | {yn(a_own)} | {yn(b)} |")
lines.append("")
lines.append("| scene | configuration | (a) image, nominal: cascades lower | (a) image, mean over N: cascades lower | (a) grid space, pooled: cascades lower | (a) grid space, owned cells: cascades lower | (b) cascades ≤ 1/3 of 64³ ms |")
lines.append("|---|---|---|---|---|---|---|")
lines += verdicts
text = "\n".join(lines) + "\n"
with open(f"{out}/table.md", "w") as f: f.write(text)
print(text)
EOF
echo "measure_cascades: wrote $OUT/table.md in $(( $(date +%s) - start )) s"
