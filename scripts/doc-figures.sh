#!/usr/bin/env bash
# Regenerates the figures the docs quote from runs of the program into
# docs/figures/, where the docs and the tests find them.
#
#   scripts/doc-figures.sh            the seeded figures (power, pilot) and the
#                                     wall-clock figures of pilot, power, generate
#   scripts/doc-figures.sh --timing   also the presenter's timing figures
#                                     (tests/present_window.rs under Xvfb, 5 runs)
#   scripts/doc-figures.sh --bench    also the criterion benchmarks of one
#                                     layout's texture work (pinned to one core)
#                                     and of the whole default set (2 cores)
#
# The seeded figures (docs/figures/power-*.txt, pilot-thesis.txt, size.txt) are what
# the program prints; tests/docs_figures.rs reruns them and checks that the
# docs quote these files. Figures measured on this machine (speed.txt,
# timing-present.txt) start with the machine, the load and the date.
#
# TEXSEARCH=path/to/texsearch uses that binary instead of building the
# release one. Nothing outside docs/figures/ and a temporary folder is
# written.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
figures="$root/docs/figures"
timing=no
bench=no
for arg in "$@"; do
  case "$arg" in
    --timing) timing=yes ;;
    --bench) bench=yes ;;
    *) echo "usage: scripts/doc-figures.sh [--timing] [--bench]" >&2; exit 2 ;;
  esac
done

if [[ -z "${TEXSEARCH:-}" ]]; then
  (cd "$root" && cargo build --release --bin texsearch)
  TEXSEARCH="$root/target/release/texsearch"
fi
TEXSEARCH=$(realpath "$TEXSEARCH")

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# A checkout's sources only: the experiment and the layout examples.
mkdir -p "$work/experiments" "$work/stimuli"
cp "$root"/experiments/*.toml "$root"/experiments/*.md "$work/experiments/"
cp "$root"/stimuli/*.toml "$root"/stimuli/*.json "$work/stimuli/"
mkdir -p "$figures"

machine() {
  echo "# machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'), $(nproc) cores"
  echo "# load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "# date: $(date -u +%Y-%m-%dT%H:%MZ)"
  echo "# binary: ${TEXSEARCH#"$root"/} ($("$TEXSEARCH" --version)); sources at commit $(git -C "$root" rev-parse --short HEAD)$(git -C "$root" diff --quiet HEAD -- src Cargo.toml Cargo.lock || echo ', src/ changed since')"
}

# `seeded NAME ARGS...`: the output of `texsearch ARGS` (progress lines and
# the time taken left out, they are not figures) into NAME.txt, headed by
# the command.
seeded() {
  local name=$1
  shift
  {
    echo "\$ texsearch $*"
    (cd "$work" && "$TEXSEARCH" "$@" 2>/dev/null) \
      | grep -v -e ' in [0-9.]* s$' -e '^wrote ' -e '^sessions: ' -e '^report: '
  } >"$work/figures.partial"
  mv "$work/figures.partial" "$figures/$name.txt"
  echo "wrote docs/figures/$name.txt"
}

# `timed LABEL ARGS...`: one line `LABEL<TAB>wall_s<TAB>cpu_s<TAB>max_rss_mb`.
timed() {
  local label=$1
  shift
  (cd "$work" && /usr/bin/time -f "%e %U %S %M" -o "$work/time.txt" "$TEXSEARCH" "$@" >/dev/null 2>&1)
  read -r wall user sys rss <"$work/time.txt"
  printf '%s\t%s\t%.2f\t%.0f\n' "$label" "$wall" "$(echo "$user + $sys" | bc)" "$(echo "$rss / 1024" | bc)"
}

# Generate the default set first, so that the figures below do not include it.
(cd "$work" && "$TEXSEARCH" generate >/dev/null 2>&1)

seeded power-thesis power --subjects 10,21,40 --runs 1000
seeded power-saliency power --subjects 10,21,40 --runs 1000 --observer saliency
seeded power-lmm power --model lmm --subjects 21 --runs 1000
seeded pilot-thesis pilot

# The size of each test the power table can use, at 2,000 null experiments
# per number of subjects (seeded, but too long for the tests to rerun: the
# file starts with a comment, not a command).
{
  echo "# size of each test under the default observer: texsearch power, 2000 runs per number of subjects"
  for model in "anova" "lmm --random intercepts" "lmm --random subject-condition"; do
    # shellcheck disable=SC2086 # the model's words are separate arguments
    echo "\$ texsearch power --subjects 10,21 --runs 2000 --model $model"
    # shellcheck disable=SC2086
    (cd "$work" && "$TEXSEARCH" power --subjects 10,21 --runs 2000 --model $model 2>/dev/null) \
      | grep -v -e ' in [0-9.]* s$' -e '^wrote ' -e '^$'
  done
} >"$work/figures.partial"
mv "$work/figures.partial" "$figures/size.txt"
echo "wrote docs/figures/size.txt"

{
  machine
  echo "# /usr/bin/time, one run each, after the default set was generated once"
  printf 'command\twall_s\tcpu_s\tmax_rss_mb\n'
  timed "texsearch generate --force" generate --force
  timed "texsearch pilot" pilot
  timed "texsearch power --subjects 10,21,40 --runs 1000" power --subjects 10,21,40 --runs 1000
  timed "texsearch power --model lmm --subjects 21 --runs 1000" power --model lmm --subjects 21 --runs 1000
} >"$work/figures.partial"
mv "$work/figures.partial" "$figures/speed.txt"
echo "wrote docs/figures/speed.txt"

if [[ $timing == yes ]]; then
  out="$figures/timing-present.txt"
  {
    machine
    echo "# tests/present_window.rs::timing_onset_frame_intervals_and_click_latency, Xvfb + openbox, 5 runs"
    for _ in 1 2 3 4 5; do
      (cd "$root" && cargo test --test present_window timing -- --nocapture 2>/dev/null) \
        | grep '^refresh '
    done
  } >"$work/figures.partial"
  mv "$work/figures.partial" "$out"
  echo "wrote docs/figures/timing-present.txt"
fi

if [[ $bench == yes ]]; then
  out="$figures/bench.txt"
  criterion="$root/target/criterion"
  {
    machine
    echo "# cargo bench (criterion, release profile); median of the samples"
    echo "# texture_1024x768 pinned to one core (taskset -c 0); default set on $(nproc) cores"
    # Built first on every core; only the measurement is pinned.
    (cd "$root" && cargo bench --bench texture --bench generate --no-run >/dev/null 2>&1)
    (cd "$root" && taskset -c 0 cargo bench --bench texture -- texture_1024x768 >/dev/null 2>&1)
    (cd "$root" && cargo bench --bench generate -- "default set" >/dev/null 2>&1)
    printf 'benchmark\tmedian_ms\n'
    python3 - "$criterion" <<'PY'
import json, pathlib, sys
for bench in sorted(pathlib.Path(sys.argv[1]).glob("*/*/new/benchmark.json")):
    full_id = json.loads(bench.read_text())["full_id"]
    if not full_id.startswith(("texture_1024x768/", "default set/")):
        continue
    median_ns = json.loads((bench.parent / "estimates.json").read_text())["median"]["point_estimate"]
    print(f"{full_id}\t{median_ns / 1e6:.1f}")
PY
  } >"$work/figures.partial"
  mv "$work/figures.partial" "$out"
  echo "wrote docs/figures/bench.txt"
fi
