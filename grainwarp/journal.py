"""Resumable studies (grainwarp.studies): each finished case is saved as it ends, so `--resume` skips it.

    journal = Journal(a.out, vars(a), resume=a.resume)
    cell = journal.run(("jacobi", 2.0, 0.5), lambda: run_cell(...))   # cached or computed
    ...
    journal.done()                                                      # the study finished

The journal is `OUT.journal.json`, rewritten atomically (a temporary file, fsync, rename)
after every case: a study killed at any point keeps every case that finished, and
`--resume` with the same options runs only the rest. The cases are deterministic, so a
resumed study's results are those of an uninterrupted one. Without --out there is no
journal (nothing to resume).
"""

from __future__ import annotations

import json
import os

from .checks import InputError

FREE = ("resume", "out", "device")  # options a resumed study may change


class Journal:
    def __init__(self, out: str | None, args: dict, resume: bool = False):
        self.path = None if out is None else f"{out}.journal.json"
        self.args = {k: v for k, v in args.items() if k not in FREE}
        self.cases: dict = {}
        if resume:
            if self.path is None or not os.path.exists(self.path):
                raise InputError(f"--resume: no journal {self.path!r} to resume (give the --out of the interrupted run)")
            with open(self.path) as f:
                saved = json.load(f)
            for k, v in self.args.items():
                if saved["args"].get(k) != v:
                    raise InputError(f"--resume: --{k.replace('_', '-')} is {v!r} here but {saved['args'].get(k)!r} in "
                                     "the study being resumed (give the same options)")
            self.cases = saved["cases"]
        self.skipped = 0

    @staticmethod
    def _key(key) -> str:
        return json.dumps(key)

    def run(self, key, compute):
        """The case's result: from the journal when it finished before, else computed now
        and saved at once."""
        k = self._key(key)
        if k in self.cases:
            self.skipped += 1
            return self.cases[k]
        result = compute()
        self.cases[k] = result
        self._save()
        return result

    def _save(self):
        if self.path is None:
            return
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        tmp = f"{self.path}.tmp"
        with open(tmp, "w") as f:
            json.dump({"args": self.args, "cases": self.cases}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def done(self):
        """The study finished (its outputs written): the journal is no longer needed."""
        if self.path is not None and os.path.exists(self.path):
            os.remove(self.path)
