"""Run ``hemosph`` (its CLI) in this process and signal it at a chosen point, for the kill-and-resume tests
(tests/test_kill_resume.py); a test helper, not a test module.

    python tests/kill_child.py SIGNAL WHERE N -- hemosph-cli-args...

SIGNAL: KILL, TERM or INT, sent to this process with ``os.kill`` (so it lands at a known point, as a signal
from outside lands at whatever point the run has reached).  WHERE and N:

* ``step N``: right after the solver's step number N returns (``Simulation.step``);
* ``commit N``: right after the N-th file commit of the store (``hemosph.io.store._commit_tmp``: a part, a
  checkpoint, geometry.json, scene.toml or the manifest renamed into place);
* ``precommit N``: right before it (the temp file is written and fsync'd, not yet renamed).

Exits with the CLI's return code (0 when the point was never reached); a SIGKILL'd run dies with -9.
"""

import os
import signal
import sys


def main(argv):
    sig, where, n = getattr(signal, f"SIG{argv[0]}"), argv[1], int(argv[2])
    # Ctrl-C as at a terminal: a test run started in the background (a shell job, some CI runners) inherits
    # SIGINT ignored, and Python then installs no KeyboardInterrupt handler, so the signal would do nothing
    signal.signal(signal.SIGINT, signal.default_int_handler)
    args = argv[argv.index("--") + 1:]

    def fire():
        os.kill(os.getpid(), sig)

    if where == "step":
        from hemosph.run.solver import Simulation

        step = Simulation.step

        def stepped(self):
            dt = step(self)
            if self.step_count == n:
                fire()
            return dt

        Simulation.step = stepped
    elif where in ("commit", "precommit"):
        import hemosph.io.store as store

        commit, count = store._commit_tmp, [0]

        def committed(tmp, path):
            count[0] += 1
            if where == "precommit" and count[0] == n:
                fire()
            commit(tmp, path)
            if where == "commit" and count[0] == n:
                fire()

        store._commit_tmp = committed
    else:
        raise SystemExit(f"kill_child: WHERE must be step, commit or precommit, got {where!r}")
    from hemosph.app import cli

    return cli.main(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
