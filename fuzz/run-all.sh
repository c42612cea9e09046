#!/usr/bin/env bash
# Builds the fuzz targets once, runs every target (or those named) for SECONDS each, one after the
# other (one job, one core), minimises each corpus (libFuzzer -merge=1, what `cargo fuzz cmin`
# does), and prints one line of figures per target:
#   target  seconds run  executions  cov  ft  corpus files/bytes  crash artifacts  exit status
# Usage: fuzz/run-all.sh SECONDS [TARGET...]   (from anywhere; needs cargo-fuzz and the nightly
# toolchain, see docs/fuzzing.md). FUZZ_SANITIZER=none skips AddressSanitizer. Logs go to
# fuzz/logs/<target>.log, crash inputs to fuzz/artifacts/<target>/ (both git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:?usage: fuzz/run-all.sh SECONDS [TARGET...]}
shift
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo +nightly fuzz list)
fi
sanitizer=${FUZZ_SANITIZER:-address}
cargo +nightly fuzz build -s "$sanitizer" >&2
bin_dir=fuzz/target/$(rustc +nightly -vV | sed -n 's/^host: //p')/release
mkdir -p fuzz/logs
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  log="fuzz/logs/$t.log"
  status=0
  start=$(date +%s)
  "$bin_dir/$t" -artifact_prefix="fuzz/artifacts/$t/" -max_total_time="$secs" -timeout=10 \
    -rss_limit_mb=2048 -max_len=4096 -dict=fuzz/dict/values.dict -print_final_stats=1 \
    "fuzz/corpus/$t" >"$log" 2>&1 || status=$?
  ran=$(($(date +%s) - start))
  line=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  execs=$(sed -nE 's/^stat::number_of_executed_units: *([0-9]+).*/\1/p' "$log")
  cov=$(sed -nE 's/.*cov: ([0-9]+).*/\1/p' <<<"$line")
  ft=$(sed -nE 's/.*ft: ([0-9]+).*/\1/p' <<<"$line")
  crashes=$(find "fuzz/artifacts/$t" -type f | wc -l)
  min="fuzz/corpus/.min-$t"
  rm -rf "$min" && mkdir -p "$min"
  if "$bin_dir/$t" -merge=1 -timeout=10 "$min" "fuzz/corpus/$t" >"fuzz/logs/$t.merge.log" 2>&1; then
    rm -rf "fuzz/corpus/$t" && mv "$min" "fuzz/corpus/$t"
  else
    rm -rf "$min"
  fi
  files=$(find "fuzz/corpus/$t" -type f | wc -l)
  bytes=$(du -sb "fuzz/corpus/$t" | cut -f1)
  echo "$t ${ran}s execs=${execs:-?} cov=${cov:-?} ft=${ft:-?} corpus=${files}files/${bytes}B artifacts=$crashes exit=$status"
done
