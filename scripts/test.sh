#!/usr/bin/env bash
# The project's test command. It first runs every scripts/setup.d/*.sh: each
# installs something the tests need (Debian packages, the BIDS validator) when
# it is missing — with apt-get or npm when run as root — or, when it cannot,
# says exactly what is missing and fails. Then it runs the whole test suite.
# Extra arguments go to `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
for setup in scripts/setup.d/*.sh; do
    [ -e "$setup" ] || continue
    bash "$setup"
done
exec cargo test "$@"
