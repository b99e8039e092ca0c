#!/usr/bin/env bash
# Regenerates docs/cli.md from the CLI's own help texts: scripts/cli-doc.sh [path/to/trimlab]
# (tests/tools/cli_doc_test.cc fails when a command is missing from docs/cli.md).
set -euo pipefail
cd "$(dirname "$0")/.."
t=${1:-build/bin/trimlab}
{
  cat <<'HEAD'
# trimlab command-line reference

Generated from `trimlab <command> --help` by `scripts/cli-doc.sh`; edit the help texts in
`tools/cmd_<command>.cc`, then regenerate.

## Common behaviour

- **Exit codes**: `0` success; `1` the job ran but its result failed a quality check (its result
  file is written only with `--force`, and then the exit code stays 1; an HTML report asked for
  is written either way, so it shows which check failed); `2` bad input or usage (unreadable or
  malformed file, unknown option, bad value, a capture that cannot support the job).
- **Errors** name the file, the line where there is one, and the problem, on stderr:
  `trimlab mag: error: cap.csv:17: column 'my': 'abc' is not a number`.
- **Outputs** are written atomically (a temporary file beside the target, flushed, renamed over
  the target, then the directory flushed): a failed run never leaves a partial file and never
  clobbers an existing one; SIGINT, SIGTERM and SIGHUP during the write remove the temporary
  file. Refused with exit 2 before any work: an output that is also an input of the run (`fuse
  --trim T --output T`, through a link or another spelling of the path too), two outputs naming
  one file (`mag --output F --report F`), and a symbolic link at an output path (a write never
  goes through a link). Commands that merge sections into a trim file (`mag`, `imu`) hold a lock
  on `<trim>.lock` beside it from reading to renaming, so two runs on one trim file keep both
  sections. `--output -` writes to standard output where the output is text (the CSV of `fuse`,
  `ecompass`, `virtual-gyro` and `simulate`); elsewhere it is refused.
- **Options** are written `--name value` or `--name=value`; booleans `--name` / `--noname`; dashes
  and underscores in names are the same. `--quiet` prints only errors, `--verbose` adds solver
  details. Unknown options are errors, never ignored, and so is an option given twice.
- **Inputs** are capture CSV files (docs/conventions.md#capture-csv) or HDF5 files (`.h5`,
  `.hdf5`, one dataset per sensor as in BROAD).

HEAD
  echo "## Commands"
  echo
  $t help | awk '/^Commands:/{f=1;next} /^$/{if(f)exit} f{print "- `" $1 "`:" substr($0, index($0,$2)-1)}'
  for c in $($t help | awk '/^Commands:/{f=1;next} /^$/{if(f)exit} f{print $1}'); do
    echo
    echo "## trimlab $c"
    echo
    echo '```'
    $t "$c" --help
    echo '```'
  done
} > docs/cli.md
echo "wrote docs/cli.md"
