"""Edge judgements: reuse of targets across edges, and judged edges kept on disk.

* :class:`TargetCache` — the servo target of a node (desired feature, interaction matrix) is built
  once and reused by every edge that ends at that node (a split edge u -> m -> v reuses v's), within
  a byte budget (least recently used out first).
* :class:`EdgeJudge` — the context the workers run: a checker and its target cache.
* :class:`EdgeStore` — judged edges appended to a JSON-lines file beside the memory, keyed by the
  digest of what shapes a verdict (scene model, sensor, servo settings) and the two poses, so a plan
  that was killed, extended (one goal more) or re-run re-judges nothing. One line per verdict, each
  written with a single ``write`` on a file opened in append mode and flushed at once: a kill leaves
  at most a truncated last line, which reading skips.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

from .interfaces import NavigabilityChecker, Verdict
from .virtual_memory import pose_key

TARGET_BUDGET = 768 * 2**20  # bytes of targets kept per process


def _nbytes(obj: Any) -> int:
    """Approximate size (bytes) of a target: the arrays among its attributes."""
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    d = getattr(obj, "__dict__", None)
    if not d:
        return 1024
    return sum(v.nbytes for v in d.values() if isinstance(v, np.ndarray)) + 1024


class TargetCache:
    """``get(wMc)`` = ``checker.target(wMc)``, built once per pose while it fits ``budget`` bytes."""

    def __init__(self, checker: NavigabilityChecker, budget: int = TARGET_BUDGET) -> None:
        self.checker, self.budget = checker, int(budget)
        self._items: OrderedDict[tuple, tuple[Any, int]] = OrderedDict()
        self._bytes = 0
        self.hits = self.misses = 0

    def get(self, wMc: np.ndarray) -> Any:
        k = pose_key(wMc)
        hit = self._items.get(k)
        if hit is not None:
            self._items.move_to_end(k)
            self.hits += 1
            return hit[0]
        self.misses += 1
        t = self.checker.target(wMc)
        n = _nbytes(t)
        self._items[k] = (t, n)
        self._bytes += n
        while self._bytes > self.budget and len(self._items) > 1:
            _, (_, m) = self._items.popitem(last=False)
            self._bytes -= m
        return t


class EdgeJudge:
    """Judge edges ``(wMa, wMb)`` with ``checker``, targets from a :class:`TargetCache`."""

    def __init__(self, checker: NavigabilityChecker, budget: int = TARGET_BUDGET) -> None:
        self.checker = checker
        self.targets = TargetCache(checker, budget)

    def judge(self, wMa: np.ndarray, wMb: np.ndarray) -> Verdict:
        return self.checker.judge(wMa, self.targets.get(wMb), wMb)


def judge_item(judge: EdgeJudge, item: tuple[np.ndarray, np.ndarray]) -> Verdict:
    """Module-level task for the worker pools: ``item = (wMa, wMb)``."""
    return judge.judge(*item)


EdgeKey = tuple[tuple[float, ...], tuple[float, ...]]


def verdict_to_json(v: Verdict) -> dict:
    out = getattr(v, "outcome", None)
    return {"ok": bool(v.navigable), "reason": v.reason, "it": int(v.iterations),
            "err": None if v.position_error is None else float(v.position_error),
            "s": float(v.seconds), "unusable": bool(v.target_unusable),
            "outcome": None if out is None else out.value}


def verdict_from_json(d: dict) -> Verdict:
    from ..outcome import Outcome

    out = d.get("outcome")
    return Verdict(bool(d["ok"]), str(d["reason"]), int(d["it"]), d.get("err"), float(d.get("s", 0.0)),
                   bool(d.get("unusable", False)), None if out is None else Outcome(out))


class EdgeStore:
    """Append-only verdicts of one verdict digest: ``DIR/<digest[:16]>.jsonl`` (module doc).

    ``load()`` returns the stored ``{edge key: Verdict}`` (a truncated or corrupt line is skipped);
    ``add(key, verdict)`` appends one line; ``extra`` records (e.g. convergence domains) are stored
    as ``{"kind": NAME, "key": ..., "value": ...}`` lines with :meth:`put` / :meth:`get`.
    """

    def __init__(self, directory: str | Path, digest: str) -> None:
        self.dir = Path(directory)
        self.digest = digest
        self.path = self.dir / f"{digest[:16]}.jsonl"
        self._fd: int | None = None
        self.loaded = 0
        self.written = 0
        self._extra: dict[tuple[str, str], Any] = {}

    def load(self) -> dict[EdgeKey, Verdict]:
        out: dict[EdgeKey, Verdict] = {}
        if not self.path.is_file():
            return out
        with open(self.path, "rb") as f:
            for line in f:
                try:
                    d = json.loads(line)
                    if d.get("digest", self.digest) != self.digest:
                        continue
                    if "kind" in d:
                        self._extra[(d["kind"], d["key"])] = d["value"]
                        continue
                    key = (tuple(float(x) for x in d["a"]), tuple(float(x) for x in d["b"]))
                    out[key] = verdict_from_json(d["v"])
                except (ValueError, KeyError, TypeError):
                    continue  # a line cut by a kill, or not ours
        self.loaded = len(out)
        return out

    def _write(self, record: dict) -> None:
        if self._fd is None:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            if os.fstat(self._fd).st_size:  # a line cut by a kill must not glue onto ours
                with open(self.path, "rb") as f:
                    f.seek(-1, os.SEEK_END)
                    if f.read(1) != b"\n":
                        os.write(self._fd, b"\n")
        os.write(self._fd, (json.dumps(record, separators=(",", ":")) + "\n").encode())

    def add(self, key: EdgeKey, verdict: Verdict) -> None:
        self._write({"a": list(key[0]), "b": list(key[1]), "v": verdict_to_json(verdict)})
        self.written += 1

    def get(self, kind: str, key: str) -> Any:
        return self._extra.get((kind, key))

    def put(self, kind: str, key: str, value: Any) -> None:
        self._extra[(kind, key)] = value
        self._write({"kind": kind, "key": key, "value": value})

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
