#!/bin/bash
# How a reduction's cost grows with pixels, stars per frame and frames (docs/performance.md#scaling):
# simulated 1-m preset frames, detect + gauss + wgauss + epsf + match + order-4 plate, one thread,
# release build; prints seconds of CPU, wall and peak memory per case (/usr/bin/time).
#   benches/scaling.sh [WORKDIR]
set -euo pipefail
root=$(realpath "$(dirname "$0")/..")
work=$(realpath -m "${1:-$root/target/scaling}")
exe=$root/target/release/astroplate
cargo build --release -q --manifest-path "$root/Cargo.toml"
mkdir -p "$work"
case_run() { # name frames size stars
    local d=$work/$1
    rm -rf "$d"
    mkdir -p "$d"
    printf '[[stage]]\nstage = "simulate"\npreset = "ynao-1m-m35"\nframes = %s\nwidth = %s\nheight = %s\nn_stars = %s\nseed = 2\n' \
        "$2" "$3" "$3" "$4" > "$d/sim.toml"
    "$exe" simulate "$d/sim.toml" --out "$d/sim" 2>/dev/null
    printf '[run]\nname = "%s"\n[input]\nframes = ["sim/*.fits"]\ncatalog = "sim/catalog_gaia.csv"\n[[stage]]\nstage = "detect"\n[[stage]]\nstage = "center"\nmethods = ["gauss", "wgauss", "epsf"]\n[[stage]]\nstage = "match"\n[[stage]]\nstage = "plate"\norder = 4\n[instrument]\nscale_arcsec_per_px = 0.209\n' \
        "$1" > "$d/reduce.toml"
    /usr/bin/time -o "$d/time.txt" -f '%U %S %e %M' "$exe" run "$d/reduce.toml" --out "$d/out" --threads 1 2>/dev/null
    read -r user sys wall kb < "$d/time.txt"
    awk -v n="$1" -v f="$2" -v s="$3" -v k="$4" -v u="$user" -v y="$sys" -v w="$wall" -v m="$kb" \
        'BEGIN { printf "| %s | %d | %d^2 | %d | %.2f | %.3f | %.2f | %.0f |\n", n, f, s, k, u + y, (u + y) / f, w, m / 1024 }'
}
echo "| case | frames | pixels | stars | CPU s | CPU s per frame | wall s | peak MiB |"
echo "|---|---|---|---|---|---|---|---|"
case_run px1024 2 1024 82
case_run px2048 2 2048 330
case_run px4096 2 4096 1320
case_run st100 2 2048 100
case_run st1000 2 2048 1000
case_run fr4 4 2048 330
case_run fr8 8 2048 330
case_run fr16 16 2048 330
