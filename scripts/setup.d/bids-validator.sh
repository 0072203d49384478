#!/usr/bin/env bash
# Installs the official BIDS validator (npm package bids-validator 1.15.0)
# into tools/bids-validator/, which tests/experiment_bids.rs runs on the
# dataset `texsearch export bids` writes. Idempotent: quiet and quick when the
# pinned version is already there. Needs node and npm (Node 20 works).
set -euo pipefail
version=1.15.0
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
dir="$root/tools/bids-validator"
bin="$dir/node_modules/.bin/bids-validator"
installed="$dir/node_modules/bids-validator/package.json"
if [ -x "$bin" ] && [ -f "$installed" ] && grep -q "\"version\": \"$version\"" "$installed"; then
  exit 0
fi
if ! command -v npm >/dev/null 2>&1; then
  echo "bids-validator.sh: npm not found; install Node.js 20 and npm first" >&2
  exit 1
fi
echo "installing bids-validator@$version into $dir" >&2
mkdir -p "$dir"
[ -f "$dir/package.json" ] || echo '{"name":"texsearch-tools","private":true}' >"$dir/package.json"
npm install --prefix "$dir" --no-audit --no-fund --loglevel=error "bids-validator@$version" >&2
[ -x "$bin" ] || { echo "bids-validator.sh: $bin missing after npm install" >&2; exit 1; }
