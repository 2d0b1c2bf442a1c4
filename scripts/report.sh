#!/usr/bin/env bash
# Regenerates the documentation's figures from the CLI: measures into out/report/ (not
# committed), then `lpv report` writes docs/img/cornell_compare.png,
# docs/img/cornell_directional_compare.png and the tables between
# the report:begin/end markers of README.md and docs/*.md, and the sweep's charts are copied
# to docs/img/. Every table says the machine and date it comes from. It prints its own run
# time; REPORT_QUICK=1 cuts the reference samples, the oracles' rays and the sweep to a
# smoke test (figures noisier).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release -p lpv-cli --bin lpv
LPV=target/release/lpv
OUT=out/report
QUICK=${REPORT_QUICK:-0}
mkdir -p "$OUT" docs/img
start=$(date +%s)

if [ "$QUICK" = 1 ]; then CORNELL_SPP=256; CONF_SPP=64; ORACLE_RAYS=256; else CORNELL_SPP=4096; CONF_SPP=1024; ORACLE_RAYS=5184; fi

# A cached reference of SCENE in DIR at SPP samples and BOUNCES bounces (reference.json
# names the bounces where more than one), rendered when missing or different.
# Arguments: DIR SCENE SPP BOUNCES.
cached_reference() {
    local dir=$1 scene=$2 spp=$3 bounces=$4 json="$1/reference.json" same
    same=0
    if grep -qs "\"spp\": $spp," "$json"; then
        if [ "$bounces" = 1 ]; then ! grep -qs '"bounces"' "$json" && same=1;
        else grep -qsE "\"bounces\": \"?$bounces\"?," "$json" && same=1; fi
    fi
    [ "$same" = 1 ] || "$LPV" reference "$scene" --spp "$spp" --bounces "$bounces" --out "$dir"
}

# One scene: a cached reference (REF_BOUNCES bounces, default 1), then one lpv render +
# lpv compare per configuration. Arguments: NAME SCENE SPP, then "LABEL|ARGS" rows (the
# first is the default); "LABEL|ARGS|RENDER_ARGS" adds options of lpv render alone.
measure_scene() {
    local name=$1 scene=$2 spp=$3; shift 3
    local dir="$OUT/$name"
    mkdir -p "$dir"
    cached_reference "$dir/reference" "$scene" "$spp" "${REF_BOUNCES:-1}"
    rm -rf "$dir/renders"
    local i=0 row label args rdir extra
    for row in "$@"; do
        label=${row%%|*}; args=${row#*|}; extra=
        if [ "$args" != "${args#*|}" ]; then extra=${args#*|}; args=${args%%|*}; fi
        rdir=$(printf '%s/renders/%02d-%s' "$dir" "$i" "$(echo "$label" | tr -c 'a-zA-Z0-9' '_' | cut -c1-40)")
        # shellcheck disable=SC2086
        mkdir -p "$rdir"
        "$LPV" render "$scene" --out "$rdir" $args $extra > "$rdir/render.log"
        "$LPV" compare "$rdir/indirect.exr" "$dir/reference/reference.exr" --json > "$rdir/compare.json"
        # The frame time: the median of 5 warm frames (render.json's total is one cold run).
        "$LPV" grid "$scene" --out "$rdir/grid" --repeat 5 $args > "$rdir/grid.log"
        echo "$label" > "$rdir/label.txt"
        echo "$args" > "$rdir/args.txt"
        echo "report: $name / $label: $(tr -d '\n ' < "$rdir/compare.json" | cut -c1-80)"
        i=$((i + 1))
    done
    # With RETIME=1 every row timed twice more, in turn (the bounce tables' ratios to their
    # one-bounce rows, on a shared machine; lpv report takes each row's median run).
    if [ "${RETIME:-0}" = 1 ]; then
        for r in 2 3; do
            for rdir in "$dir"/renders/*/; do
                # shellcheck disable=SC2046
                "$LPV" grid "$scene" --out "$rdir/grid_$r" --repeat 5 $(cat "$rdir/args.txt") > "$rdir/grid_$r.log"
            done
        done
    fi
    # The default (first row) and the yardstick timed twice more, alternately: the machine is
    # shared, so their ratio comes from interleaved runs (lpv report takes each row's
    # median run).
    local first yard r
    first=$(find "$dir/renders" -maxdepth 1 -name '00-*' | head -1)
    yard=$(grep -l yardstick "$dir"/renders/*/label.txt 2>/dev/null | head -1 | xargs -r dirname || true)
    if [ -n "$yard" ]; then
        for r in 2 3; do
            for rdir in "$first" "$yard"; do
                # shellcheck disable=SC2046
                "$LPV" grid "$scene" --out "$rdir/grid_$r" --repeat 5 $(cat "$rdir/args.txt") > "$rdir/grid_$r.log"
            done
        done
    fi
}

# One more row of a measured scene: the exact grid of B bands (`lpv oracle`, the default's
# placement) shaded by `lpv render --from-grid` as the default's grid is, then compared.
# No frame time (no grid/): the report shows "—". Arguments: NAME SCENE RAYS B.
measure_oracle() {
    local name=$1 scene=$2 rays=$3 bands=$4
    local dir="$OUT/$name" i rdir label
    "$LPV" oracle "$scene" --out "$dir/oracle$bands" --rays "$rays" --bands "$bands" > "$dir/oracle$bands.log"
    i=$(find "$dir/renders" -mindepth 1 -maxdepth 1 -type d | wc -l)
    label="exact $bands-band grid (\`lpv oracle --bands $bands\`, $rays rays per cell) read the same way"
    rdir=$(printf '%s/renders/%02d-oracle%s' "$dir" "$i" "$bands")
    mkdir -p "$rdir"
    "$LPV" render "$scene" --out "$rdir" --from-grid "$dir/oracle$bands" > "$rdir/render.log"
    "$LPV" compare "$rdir/indirect.exr" "$dir/reference/reference.exr" --json > "$rdir/compare.json"
    echo "$label" > "$rdir/label.txt"
    echo "report: $name / $label: $(tr -d '\n ' < "$rdir/compare.json" | cut -c1-80)"
}

ROWS=(
    "default (balanced: gather's probe hierarchy, 32³, RSM 512, 32 directions)|"
    "\`--quality fast\` (probe hierarchy, 16³, RSM 256, 32 directions)|--quality fast"
    "yardstick: classic LPV (\`--formulation directional --grid 16 --steps 16\`)|--formulation directional --grid 16 --steps 16"
    "\`--quality accurate\` (probe hierarchy, 32³, RSM 1024, 128 directions)|--quality accurate"
    "\`--tuning probes=off\` (the full march, 128 directions: the default before the probes)|--tuning probes=off"
    "\`--quality fast --tuning probes=off\` (the full march, 16³, 64 directions)|--quality fast --tuning probes=off"
    "\`--grid 16\` (RSM 512)|--grid 16"
    "\`--grid 64\`|--grid 64"
    "\`--formulation directional\` (propagation, 64 steps: the default before the gather)|--formulation directional"
    "\`--formulation corrected\` (the notes' transport, 64 steps)|--formulation corrected"
    "\`--tuning occlusion=off\` (no occlusion)|--tuning occlusion=off"
    "\`--temporal 8\` (animated mode: frame ms of a frame that updates 1/8 of the rays; the image converged)|--temporal 8"
    "\`--quality fast --temporal 4\` (animated mode, fast)|--quality fast --temporal 4"
)
measure_scene cornell scenes/cornell_spot.json "$CORNELL_SPP" "${ROWS[@]}"
# Surfaces by light type (issue 26): the same box lit by a point and a directional light,
# the default and the yardstick; for all three lights the oracle's grid read the same way.
measure_scene cornell_point scenes/cornell_point.json "$CORNELL_SPP" "${ROWS[0]}" "${ROWS[2]}"
measure_scene cornell_directional scenes/cornell_directional.json "$CORNELL_SPP" "${ROWS[0]}" "${ROWS[2]}"
for bands in 2 3; do
    measure_oracle cornell scenes/cornell_spot.json "$ORACLE_RAYS" "$bands"
    measure_oracle cornell_point scenes/cornell_point.json "$ORACLE_RAYS" "$bands"
    measure_oracle cornell_directional scenes/cornell_directional.json "$ORACLE_RAYS" "$bands"
done
for big in conference dabrovic_sponza; do
    name=${big#dabrovic_}
    if [ -f "../shared/scenes/${big}_spot.json" ]; then
        measure_scene "$name" "../shared/scenes/${big}_spot.json" "$CONF_SPP" "${ROWS[0]}" "${ROWS[1]}" "${ROWS[2]}" "${ROWS[4]}" "${ROWS[11]}" "${ROWS[12]}"
        # The exact grids read the same way: the floor of the default's read here too.
        for bands in 2 3; do measure_oracle "$name" "../shared/scenes/${big}_spot.json" "$ORACLE_RAYS" "$bands"; done
    else
        echo "report: ../shared/scenes/${big}_spot.json absent: $name skipped"
    fi
done

# Bounces (issue 27): every scene against its all-bounce reference, and the share of the
# light the bounces add (the one-bounce reference against the two- and all-bounce ones).
BOUNCE_ROWS=(
    "one bounce (the default)|"
    "\`--bounces 2\`|--bounces 2"
    "\`--bounces all\`|--bounces all"
    "\`--temporal 8\` (animated, one bounce)|--temporal 8"
    "\`--temporal 8 --bounces all\` (animated; the image after 48 frames of a still light)|--temporal 8 --bounces all|--frames 48"
)
measure_bounces() {
    local name=$1 scene=$2 spp=$3; shift 3
    local dir="$OUT/${name}_bounces"
    REF_BOUNCES=all RETIME=1 measure_scene "${name}_bounces" "$scene" "$spp" "$@"
    "$LPV" compare "$OUT/$name/reference/reference.exr" "$dir/reference/reference.exr" --json > "$dir/share_all.json"
    if [ "${BOUNCE_SHARE_2:-0}" = 1 ]; then
        cached_reference "$dir/reference_b2" "$scene" "$spp" 2
        "$LPV" compare "$OUT/$name/reference/reference.exr" "$dir/reference_b2/reference.exr" --json > "$dir/share_2.json"
    fi
}
BOUNCE_SHARE_2=1 measure_bounces cornell scenes/cornell_spot.json "$CORNELL_SPP" "${BOUNCE_ROWS[@]}"
BOUNCE_SHARE_2=1 measure_bounces cornell_point scenes/cornell_point.json "$CORNELL_SPP" "${BOUNCE_ROWS[0]}" "${BOUNCE_ROWS[2]}"
BOUNCE_SHARE_2=1 measure_bounces cornell_directional scenes/cornell_directional.json "$CORNELL_SPP" "${BOUNCE_ROWS[0]}" "${BOUNCE_ROWS[2]}"
for big in conference dabrovic_sponza; do
    name=${big#dabrovic_}
    if [ -f "../shared/scenes/${big}_spot.json" ]; then
        measure_bounces "$name" "../shared/scenes/${big}_spot.json" "$CONF_SPP" "${BOUNCE_ROWS[@]}"
    fi
done

"$LPV" bench --json "$OUT/bench.json" > "$OUT/bench.txt"
"$LPV" stability --out "$OUT/stability" > "$OUT/stability.txt"

if [ "$QUICK" = 1 ]; then SWEEP=(--grids 8,16 --steps 8,32 --rsms 256 --probes on,off --repeats 5 --ref-spp "$CORNELL_SPP" --pt-spp 1,16 --oracle-rays 256);
else SWEEP=(--grids 8,16,32 --steps 8,32,64 --rsms 256,512 --formulations gather,directional,corrected --probes on,off --ref-spp "$CORNELL_SPP" --oracle-rays 1024); fi
# The sweep caches its reference in DIR/reference: reuse the one measured above.
mkdir -p "$OUT/sweep"
rm -rf "$OUT/sweep/reference" && cp -r "$OUT/cornell/reference" "$OUT/sweep/reference"
"$LPV" sweep scenes/cornell_spot.json --out "$OUT/sweep" --quiet "${SWEEP[@]}" > "$OUT/sweep.txt"
cp "$OUT/sweep/pareto.svg" docs/img/pareto_cornell.svg
[ -f "$OUT/sweep/pareto_grid.svg" ] && cp "$OUT/sweep/pareto_grid.svg" docs/img/pareto_grid_cornell.svg

"$LPV" report "$OUT"
for f in docs/img/*; do
    size=$(stat -c %s "$f")
    [ "$size" -le 204800 ] || echo "report: warning: $f is $size bytes (over 200 KB)"
done
echo "report: done in $(( $(date +%s) - start )) s; review 'git diff README.md docs/' before committing"
