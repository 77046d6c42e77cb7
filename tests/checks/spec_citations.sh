#!/usr/bin/env bash
# The repository explains itself: the physics spec, the task-file contract and the thesis
# errata are in it (lib/core/model.md, tools/tasks/task-format.md, lib/core/thesis_errata.md);
# every "model.md sec. N" / "model.md §N" citation in the sources and documents names a
# section that model.md has; and nothing points at them outside the repository any more.
set -euo pipefail
cd "$(dirname "$0")/../.."
python3 - <<'PY'
import pathlib, re, subprocess, sys

docs = ["lib/core/model.md", "tools/tasks/task-format.md", "lib/core/thesis_errata.md"]
missing = [d for d in docs if not pathlib.Path(d).is_file()]
if missing:
    sys.exit(f"missing: {missing}")
sections = {int(m) for m in re.findall(r"^## (\d+)\. ", pathlib.Path(docs[0]).read_text(), re.M)}
files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], capture_output=True,
                       text=True, check=True).stdout.split()
files = [f for f in files if re.search(r"\.(c|h|inc|py|md|sh|json|mk|dbc)$|Makefile$", f)]
sec = r"(?:sec\.\s*|§\s*|\\u00a7)"
cite = re.compile(rf"model\.md\s*{sec}(\d+)(?:\s*[-–]\s*{sec}?(\d+))?")
inner = re.compile(r"§(\d+)(?:\s*[-–]\s*§?(\d+))?")
bad, n = [], 0
for f in files:
    for i, line in enumerate(pathlib.Path(f).read_text(errors="replace").splitlines(), 1):
        hits = list(cite.finditer(line))
        if f == docs[0]:
            hits += list(inner.finditer(line))  # model.md citing its own sections
        for m in hits:
            lo = int(m.group(1))
            hi = int(m.group(2) or lo)
            n += 1
            if not all(k in sections for k in range(lo, hi + 1)) or hi < lo:
                bad.append(f"{f}:{i}: {m.group(0)} (model.md has sections {sorted(sections)})")
        if re.search(r"shared/(spec|research)/(model|task-format|thesis_errata|architecture)\.md", line):
            bad.append(f"{f}:{i}: points outside the repository: {line.strip()}")
if bad:
    print("\n".join(bad))
    sys.exit(1)
print(f"{n} citations of model.md sections, all of sections {sorted(sections)}; no spec path outside the repo")
PY
