#!/bin/bash
# astroplate against photutils, sep and astropy on the same frames in one run (docs/performance.md#peers).
# By hand, never in CI: makes target/peers_venv from PyPI once, builds the release binary, then
#   benches/peers/run.sh [FRAMES] [WORKDIR]      (default 4 frames in target/peers)
set -euo pipefail
root=$(realpath "$(dirname "$0")/../..")
frames=${1:-4}
work=${2:-$root/target/peers}
venv=$root/target/peers_venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q numpy scipy sep astropy photutils
fi
"$venv/bin/python" -c 'import photutils, astropy, sep; print("photutils", photutils.__version__, "astropy", astropy.__version__, "sep", sep.__version__)'
cargo build --release -q --manifest-path "$root/Cargo.toml"
exec "$venv/bin/python" "$root/benches/peers/peers.py" --astroplate "$root/target/release/astroplate" \
    --work "$work" --frames "$frames"
