"""`omx_tuner --cluster ADDRESS`: the population's rollouts in chunks on a Dask distributed cluster (issue 8).

For sweeps that outgrow one machine. The GA itself (pymoo, the seed, selection) stays in the tuner's process; each
generation's gain sets are split into one chunk per worker thread, the chunks are rolled out on the workers by
the same evaluator the local run uses (`rollout.make_evaluator`: the compiled kernel, or the plant engine when
asked for), and the indices come back in order. Every rollout is independent of the others in its chunk (one lane
each, IEEE arithmetic), so a cluster run gives the local run's costs bit for bit, hence the same gains for the
same seed (test_tuner.py checks it on a local cluster of 2 worker processes).

ADDRESS is a scheduler address (``tcp://host:8786``, as ``dask scheduler`` prints it) or ``local:N`` for a
`distributed.LocalCluster` of N worker processes on this machine. Workers need this package installed (the same
version) and its numba cache (``python -m omx_control.cli.precompile``); the optional extra is
``pip install '.[cluster]'``.
"""
from __future__ import annotations

import atexit

import numpy as np

from .rollout import FastRollout, Rollouts, StepTask, choose_engine, make_evaluator


class ClusterError(ValueError):
    """No cluster at the address given, or Dask distributed is not installed: one line, exit 2."""


_WORKER_EVALUATORS: dict = {}
"""Worker side: (task, engine, integrator) -> evaluator, built once per worker process (model arrays, kernels)."""


def _rollout_chunk(task: StepTask, engine: str, integrator: str, kp, kd, abort_index, abort_above):
    """On a worker: the chunk's Rollouts.indices (numpy arrays: picklable, small)."""
    key = (task, engine, integrator)
    evaluator = _WORKER_EVALUATORS.get(key)
    if evaluator is None:
        evaluator = _WORKER_EVALUATORS[key] = make_evaluator(task, engine, threads=1, integrator=integrator)
    if abort_index is not None and isinstance(evaluator, FastRollout):
        return evaluator(kp, kd, abort_index=abort_index, abort_above=abort_above).indices
    return evaluator(kp, kd).indices


class ClusterEvaluator:
    """(kp (P, n), kd (P, n), record=False, abort_index=None, abort_above=None) -> Rollouts, like the local
    evaluators (abort_index one criterion or one per arm, as FastRollout), with the rollouts on the cluster at
    `address` (recorded runs, a handful of arms for the report, run here)."""

    def __init__(self, task: StepTask, address: str, engine: str = "auto", integrator: str = "verlet"):
        self.task, self.integrator = task, integrator
        self.engine = choose_engine(engine)
        self._local = None
        self.client = connect(address)
        self.slots = max(1, sum(self.client.nthreads().values()))

    def __call__(self, kp, kd, record: bool = False, abort_index=None, abort_above=None) -> Rollouts:
        kp = np.atleast_2d(np.asarray(kp, dtype=float))
        kd = np.atleast_2d(np.asarray(kd, dtype=float))
        if record:
            if self._local is None:
                self._local = make_evaluator(self.task, self.engine, integrator=self.integrator)
            return self._local(kp, kd, record=True)
        num = len(kp)
        above = None if abort_above is None else np.broadcast_to(np.asarray(abort_above, dtype=float), (num,))
        watch = abort_index if abort_index is None or isinstance(abort_index, str) else list(abort_index)
        bounds = np.linspace(0, num, min(self.slots, num) + 1).round().astype(int)
        futures = [self.client.submit(_rollout_chunk, self.task, self.engine, self.integrator, kp[a:b], kd[a:b],
                                      watch if not isinstance(watch, list) else watch[a:b],
                                      None if above is None else above[a:b], pure=False)
                   for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        parts = self.client.gather(futures)
        return Rollouts({name: np.concatenate([p[name] for p in parts]) for name in parts[0]})

    def close(self) -> None:
        """Nothing to do: the client (and a local:N cluster) serve every evaluator of this process until exit."""


_CLIENTS: dict = {}
"""address -> distributed.Client of this process (a local:N cluster is started once, shut down at exit)."""


def connect(address: str):
    """The Client for `address` (module doc), made once per process. ClusterError when it cannot be made."""
    if address in _CLIENTS:
        return _CLIENTS[address]
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterError("--cluster needs Dask distributed: pip install '.[cluster]' "
                           "(or pip install distributed)") from None
    if address.startswith("local:"):
        try:
            workers = int(address.split(":", 1)[1])
        except ValueError:
            raise ClusterError(f"--cluster {address!r}: expected local:N (N worker processes)") from None
        if workers < 1:
            raise ClusterError(f"--cluster {address!r}: N must be >= 1")
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        atexit.register(lambda: (client.close(), cluster.close()))
    else:
        try:
            # Dask's connect timeout (distributed.comm.timeouts.connect, 30 s unless configured, e.g.
            # DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s): it retries a refused connection until then
            client = Client(address)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(f"--cluster {address}: cannot reach the scheduler ({exc})") from None
        atexit.register(client.close)
    _CLIENTS[address] = client
    return client
