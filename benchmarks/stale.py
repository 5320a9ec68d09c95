"""Which results are older than the code they measure, and the one command that measures them again.

    python benchmarks/stale.py             # a table: each results file, its revision, the commits since
                                           # that changed src/servonav or its benchmark script
    python benchmarks/stale.py --rerun     # re-run the stale ones, each with its recorded command line
    python benchmarks/stale.py --rerun --all   # re-run every benchmark (hours on a 2-core machine)

A results file (``benchmarks/results/NAME.json``) records the git revision it ran on; it is *stale*
when a later commit touched ``src/servonav`` or ``benchmarks/NAME.py`` (or it ran on uncommitted
code, ``+dirty``). Exit status 0; with ``--fail``, 1 when any is stale.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from readme import HEADLINES  # noqa: E402

README_SOURCES = tuple(HEADLINES)
RESULTS = ROOT / "benchmarks" / "results"


def _git(*args: str) -> str:
    out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30)
    return out.stdout.strip()


def staleness(doc: dict) -> tuple[int | None, str]:
    """``(commits since that touched the measured code, verdict)`` of one results document; None
    commits where its revision is not in this history."""
    rev = str(doc.get("git_revision", "unknown"))
    base = rev.removesuffix("+dirty")
    if not base or base == "unknown" or not _git("rev-parse", "--verify", "--quiet", f"{base}^{{commit}}"):
        return None, "revision not in this history"
    script = Path(shlex.split(str(doc.get("command") or f"{doc['name']}.py"))[0]).name  # its own script
    paths = ["src/servonav", f"benchmarks/{script}"]
    n = int(_git("rev-list", "--count", f"{base}..HEAD", "--", *paths) or 0)
    if n:
        return n, f"stale: {n} commit{'s' if n > 1 else ''} since changed its code"
    return 0, "measured on uncommitted code" if rev.endswith("+dirty") else "current"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rerun", action="store_true", help="re-run the stale benchmarks (recorded commands)")
    ap.add_argument("--all", action="store_true", help="with --rerun: every benchmark")
    ap.add_argument("--fail", action="store_true", help="exit 1 when any results file is stale")
    args = ap.parse_args()
    docs = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))]
    print("| results | revision | date | commits since that changed its code | verdict |")
    print("|---|---|---|---|---|")
    stale = []
    for doc in docs:
        n, verdict = staleness(doc)
        print(f"| {doc['name']} | {doc.get('git_revision')} | {str(doc.get('date', ''))[:10]} | "
              f"{'—' if n is None else n} | {verdict} |")
        if verdict != "current":
            stale.append(doc)
    print(f"\n{len(stale)} of {len(docs)} results files are not current")
    headline = [d["name"] for d in stale if d["name"] in README_SOURCES]
    print(f"the README's headline results ({', '.join(README_SOURCES)}): "
          + (f"{len(headline)} not current ({', '.join(headline)})" if headline else "all current"))
    if args.rerun:
        for doc in docs if args.all else stale:
            cmd = shlex.split(str(doc.get("command") or f"{doc['name']}.py"))
            script = ROOT / "benchmarks" / Path(cmd[0]).name
            print(f"\n$ python {script.relative_to(ROOT)} {' '.join(cmd[1:])}", flush=True)
            subprocess.run([sys.executable, str(script), *cmd[1:]], cwd=ROOT, check=True)
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / "readme.py")], cwd=ROOT, check=True)
    return 1 if args.fail and stale else 0


if __name__ == "__main__":
    sys.exit(main())
