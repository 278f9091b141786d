#!/usr/bin/env bash
# Regenerate the golden estimate files of the bundled recordings
# (recordings/*.golden.jsonl), used by tests/pipeline.rs. Review the diff before committing.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --quiet --workspace
for f in recordings/*.mcap; do
  ./target/debug/mountnet estimate "$f" --json > "${f%.mcap}.golden.jsonl" 2>/dev/null
  echo "wrote ${f%.mcap}.golden.jsonl ($(wc -l < "${f%.mcap}.golden.jsonl") steps)"
done
