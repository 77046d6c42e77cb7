#!/bin/bash
# cmp_plan_outputs.sh OLD [NEW]: are two planners' outputs the same bytes?
#
# Plans every shipped task (tools/tasks/*.json) and every corpus task
# (tests/data/tasks/good/*.json), each with its own headroom and as a copy with
# planner.u_headroom = i_headroom = 0, with both builds, and compares exit code, stderr and the
# four outputs: table.vtab, table.csv and trajectory.csv byte for byte, plan.json without its
# two clock lines ("wall_s", "cpu_s"). Then every refused task (tests/data/tasks/bad/*.json):
# the same exit code, the same stderr, no files. Prints one line per difference and a summary;
# exit status 1 if anything differs.
#
# OLD, NEW: a scara-plan binary, or a git revision (built once into build/bench/old-<commit>,
# as tools/bench/bench_plan.py --old does). NEW defaults to build/bin/scara-plan.
# Example: tools/bench/cmp_plan_outputs.sh b8f2ad9
set -u
root=$(cd "$(dirname "$0")/../.." && pwd)
py="$root/.venv/bin/python"
[ -x "$py" ] || py=python3

binary_of() {
    if [ -f "$1" ] && [ -x "$1" ]; then
        echo "$1"
        return 0
    fi
    local commit where
    commit=$(git -C "$root" rev-parse --short "$1") || return 1
    where="$root/build/bench/old-$commit"
    if [ ! -x "$where/build/bin/scara-plan" ]; then
        mkdir -p "$where" && git -C "$root" archive "$commit" | tar -x -C "$where" &&
            make -s -C "$where" build/bin/scara-plan > /dev/null || return 1
    fi
    echo "$where/build/bin/scara-plan"
}

old=$(binary_of "$1") || { echo "cmp_plan_outputs: cannot build or find $1" >&2; exit 2; }
new=$(binary_of "${2:-$root/build/bin/scara-plan}") || { echo "cmp_plan_outputs: no ${2:-build/bin/scara-plan}" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/h0"
"$py" - "$root" "$work/h0" <<'PY'
import glob, json, os, sys
root, out = sys.argv[1], sys.argv[2]
for f in sorted(glob.glob(root + "/tools/tasks/*.json") + glob.glob(root + "/tests/data/tasks/good/*.json")):
    d = json.load(open(f, encoding="utf-8"))
    d.setdefault("planner", {})
    d["planner"]["u_headroom"] = d["planner"]["i_headroom"] = 0
    with open(os.path.join(out, os.path.basename(f)[:-5] + "_h0.json"), "w", encoding="utf-8") as g:
        json.dump(d, g, indent=1)
PY

differ=0
n=0
run_both() { # task, tag: plan with both, outputs in $work/{old,new}/tag
    for which in old new; do
        local bin=$old
        [ $which = new ] && bin=$new
        mkdir -p "$work/$which"
        nice "$bin" "$1" -o "$work/$which/$2" --quiet > /dev/null 2> "$work/$which/$2.err"
        echo $? > "$work/$which/$2.rc"
    done
}
for t in "$root"/tools/tasks/*.json "$root"/tests/data/tasks/good/*.json "$work"/h0/*.json; do
    tag=$(basename "$(dirname "$t")")_$(basename "$t" .json)
    run_both "$t" "$tag"
    o=$work/old/$tag
    w=$work/new/$tag
    bad=""
    cmp -s "$o.rc" "$w.rc" || bad="$bad exit-code"
    cmp -s "$o.err" "$w.err" || bad="$bad stderr"
    for f in table.vtab table.csv trajectory.csv; do
        if [ -e "$o/$f" ] || [ -e "$w/$f" ]; then
            cmp -s "$o/$f" "$w/$f" || bad="$bad $f"
        fi
    done
    if [ -e "$o/plan.json" ] || [ -e "$w/plan.json" ]; then
        cmp -s <(grep -v '^  "wall_s"\|^  "cpu_s"' "$o/plan.json" 2> /dev/null) \
            <(grep -v '^  "wall_s"\|^  "cpu_s"' "$w/plan.json" 2> /dev/null) || bad="$bad plan.json"
    fi
    n=$((n + 1))
    if [ -n "$bad" ]; then
        echo "differs: ${t#"$root"/}:$bad"
        differ=$((differ + 1))
    fi
done
nb=0
for t in "$root"/tests/data/tasks/bad/*.json; do
    tag=bad_$(basename "$t" .json)
    run_both "$t" "$tag"
    o=$work/old/$tag
    w=$work/new/$tag
    files_o=$(ls "$o" 2> /dev/null | wc -l)
    files_w=$(ls "$w" 2> /dev/null | wc -l)
    nb=$((nb + 1))
    if ! cmp -s "$o.rc" "$w.rc" || ! cmp -s "$o.err" "$w.err" || [ "$files_o" != "$files_w" ]; then
        echo "differs: ${t#"$root"/}: exit code, stderr or files"
        differ=$((differ + 1))
    fi
done
echo "cmp_plan_outputs: $n plans and $nb refused tasks compared ($old against $new): $differ differ"
[ $differ -eq 0 ]
