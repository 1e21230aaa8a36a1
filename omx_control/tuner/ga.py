"""Seed 000 §IV.B's GA tuning of Kp, Kd (8 positive numbers) on pymoo, the whole population per rollout call.

Cost (seed 000 §IV.B, Table III): J = criterion + ρ Σ e_i²(t_f), criterion one of IAE, ISE, ITAE, ITSE (Table II
rows 1-4) or the phase-trajectory length L (`ptl`, eq. 63; DESIGN §7's L = ∫‖(ė, ë)‖ dt), ρ = 10⁶.

Constraint: the controller's own sample-rate check (omx_control.stability: spectral radius of the sampled loop
linearised at 5 poses from the start to the goal of the step, at --rate, lockstep delay 0) must pass; a gain set
that fails costs UNSTABLE·ρ and is not rolled out (tuned gains are therefore accepted by `--apply` and do not
make omx_controller warn at that rate).

Decision variables: x = log10 of (kp1..kp4, kd1..kd4), inside the bounds' logs. The gains span two decades
(Table III: kd 0.09 ... 2.5), so the GA's operators act on relative changes; the paper's "only constraint:
positive gains" holds by construction.

Algorithms (pymoo 0.6, seeded: the same seed gives the same gains and cost — the rollouts are deterministic):
* `ga` (default): pymoo `GA` — FloatRandomSampling (uniform in the log-bounds), binary TournamentSelection on the
  cost, SBX crossover (prob 0.9, eta 15), PolynomialMutation (prob 1/8 per variable, eta 20), FitnessSurvival
  (elitist (μ+λ): the best `population` of parents and offspring survive), duplicate elimination. MATLAB's ga
  (the paper's) differs: 5 % elites, crossover fraction 0.8, stochastic-uniform selection on rank scaling,
  scattered crossover, adaptive-feasible mutation. Offspring per generation: population − 5 % elites, as
  MATLAB evaluates (95 new rollouts for a population of 100).
* `de`: pymoo `DE` (DE/rand/1/bin, CR 0.9, F 0.8), same population.
* `cmaes`: pymoo `CMAES` (the `cma` package), λ = population, started at the log-bounds' centre, σ = 0.25 of
  the normalised range.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .rollout import StepTask, make_evaluator

CRITERIA = {"iae": "IAE", "ise": "ISE", "itae": "ITAE", "itse": "ITSE", "ptl": "L"}
"""--criterion -> the index minimised with J0 (seed 000 Table III rows 1-5)."""

ALGORITHMS = ("ga", "de", "cmaes")

DEFAULT_BOUNDS_KP = (0.5, 100.0)
"""N·m/rad. Contains every Table III kp (8.27 ... 35.89) with room on both sides."""
DEFAULT_BOUNDS_KD = (0.01, 5.0)
"""N·m·s/rad. Contains every Table III kd (0.0926 ... 2.4688)."""

PENALTY = 1.0e12
"""Cost of a rollout that did not stay finite (diverged)."""
UNSTABLE = 1.0e13
"""Cost per unit spectral radius of a gain set that fails the controller's sample-rate check (no rollout)."""


@dataclass(frozen=True)
class TuningSettings:
    criterion: str = "ise"
    population: int = 100
    generations: int = 90
    seed: int = 0
    rho: float = 1.0e6
    bounds_kp: tuple = DEFAULT_BOUNDS_KP
    bounds_kd: tuple = DEFAULT_BOUNDS_KD
    algorithm: str = "ga"
    payloads: tuple = (0.0,)
    integrator: str = "verlet"
    engine: str = "auto"
    threads: int | None = None
    early_abort: bool = True
    stability_constraint: bool = True
    cluster: str | None = None      # Dask scheduler address or local:N (tuner/cluster.py); None: this process
    stable_everywhere: bool = False  # the sample-rate constraint over the whole workspace, not only the step


def check_settings(s: TuningSettings) -> None:
    """ValueError naming the bad setting."""
    if s.criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}, got {s.criterion!r}")
    if s.algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {s.algorithm!r}")
    if s.population < 4:
        raise ValueError(f"population must be >= 4, got {s.population}")
    if s.generations < 1:
        raise ValueError(f"generations must be >= 1, got {s.generations}")
    if not (math.isfinite(s.rho) and s.rho >= 0):
        raise ValueError(f"rho must be >= 0, got {s.rho}")
    for name, (lo, hi) in (("kp", s.bounds_kp), ("kd", s.bounds_kd)):
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"bounds-{name} must be 0 < LO < HI, got {lo} {hi}")
    if not s.payloads or any(not (math.isfinite(p) and p >= 0) for p in s.payloads):
        raise ValueError(f"payloads must be >= 0 kg, got {list(s.payloads)}")


def cost_of(indices: dict, criterion: str, rho: float) -> np.ndarray:
    """J = criterion + ρ Σ e²(t_f) per rollout (P,); `indices` J0 is with ρ = 10⁶ (metrics.J0_WEIGHT)."""
    from omx_control.metrics import J0_WEIGHT
    cost = indices[CRITERIA[criterion]] + (rho / J0_WEIGHT) * indices["J0"]
    return np.where(np.isfinite(cost), cost, PENALTY)


class CostFunction:
    """Gains (P, 2n) -> cost (P,): the worst over the payload scenarios (robust tuning; one scenario by default).
    `last_scenarios` keeps the per-scenario costs (S, P) of the last call."""

    def __init__(self, task: StepTask, settings: TuningSettings):
        from dataclasses import replace
        self.settings = settings
        self.tasks = [replace(task, payload_kg=float(p)) for p in settings.payloads]
        if settings.cluster:
            from .cluster import ClusterEvaluator
            self.evaluators = [ClusterEvaluator(t, settings.cluster, settings.engine, settings.integrator)
                               for t in self.tasks]
        else:
            self.evaluators = [make_evaluator(t, settings.engine, settings.threads, settings.integrator)
                               for t in self.tasks]
        self.rollouts = 0
        self.aborted = 0
        self.unstable = 0
        self.part_counts = []
        self.check = None
        if settings.stability_constraint:
            from .constraints import SampledLoopCheck
            self.check = SampledLoopCheck(task, everywhere=settings.stable_everywhere)
        self.last_scenarios = None

    def close(self) -> None:
        """Let go of the cluster (client; a local:N cluster's workers), if any."""
        for ev in self.evaluators:
            if hasattr(ev, "close"):
                ev.close()

    def evaluate(self, kp, kd, record=False, above=None, criteria=None):
        """(cost (P,), per-scenario costs (S, P), per-scenario Rollouts list). `above`: cost threshold beyond
        which a rollout may stop early (its cost is then a partial value, still above the threshold); `criteria`:
        each arm's criterion (P,), default settings.criterion (arms of several GAs in one call: `tune_many`)."""
        from .cluster import ClusterEvaluator
        from .rollout import FastRollout
        num = len(np.atleast_2d(kp))
        crits = np.full(num, self.settings.criterion) if criteria is None else np.asarray(criteria)
        watch = [CRITERIA[c] for c in crits]
        results = [ev(kp, kd, record=record, abort_index=watch, abort_above=above)
                   if isinstance(ev, (FastRollout, ClusterEvaluator)) and above is not None
                   else ev(kp, kd, record=record)
                   for ev in self.evaluators]
        self.rollouts += num * len(results)
        per = np.empty((len(results), num))
        for criterion in np.unique(crits):
            mine = crits == criterion
            for i, r in enumerate(results):
                per[i, mine] = cost_of(r.indices, str(criterion), self.settings.rho)[mine]
        self.last_scenarios = per
        return per.max(axis=0), per, results

    def __call__(self, gains, above=None):
        """The GA's cost of gains (P, 2n) for settings.criterion (`costs`)."""
        return self.costs([(self.settings.criterion, gains, above)])[0]

    def costs(self, parts):
        """Costs of several GAs' gain sets with one rollout call: parts [(criterion, gains (P_i, 2n), above_i or
        None)] -> [cost (P_i,)]. Gain sets the controller's sample-rate check calls unstable (at the step's poses,
        settings.stability_constraint) cost UNSTABLE·ρ without a rollout; the others their rollout cost.
        `part_counts` keeps (rollouts, aborted, unstable) of each part of the last call."""
        sizes = [len(np.atleast_2d(g)) for _, g, _ in parts]
        gains = np.concatenate([np.atleast_2d(g) for _, g, _ in parts])
        crits = np.repeat(np.array([c for c, _, _ in parts]), sizes)
        part = np.repeat(np.arange(len(parts)), sizes)
        above = None
        if any(a is not None for _, _, a in parts):
            above = np.concatenate([np.broadcast_to(np.inf if a is None else np.asarray(a, dtype=float), (size,))
                                    for (_, _, a), size in zip(parts, sizes)])
        n = gains.shape[1] // 2
        cost = np.empty(len(gains))
        run = np.ones(len(gains), dtype=bool)
        if self.check is not None:
            radius = self.check.radius(gains[:, :n], gains[:, n:])
            run = radius < 1.0
            cost[~run] = UNSTABLE * radius[~run]
        aborted = np.zeros(len(gains), dtype=int)      # rollouts stopped early, per gain set (over the scenarios)
        if np.any(run):
            cost[run], _, results = self.evaluate(gains[run, :n], gains[run, n:],
                                                  above=None if above is None else above[run], criteria=crits[run])
            for r in results:
                aborted[run] += np.asarray(r.indices.get("aborted", False), dtype=bool)
        scenarios = len(self.evaluators)
        self.part_counts = [(scenarios * int(np.count_nonzero(run[part == i])),
                             int(aborted[part == i].sum()), int(np.count_nonzero(~run[part == i])))
                            for i in range(len(parts))]
        self.unstable += int(np.count_nonzero(~run))
        self.aborted += int(aborted.sum())
        return np.split(cost, np.cumsum(sizes)[:-1])


@dataclass
class GenerationReport:
    generation: int
    generations: int
    best: float
    median: float
    elapsed_s: float
    evaluations: int

    @property
    def eta_s(self) -> float:
        return self.elapsed_s / self.generation * (self.generations - self.generation)


@dataclass
class TuningResult:
    settings: TuningSettings
    kp: np.ndarray
    kd: np.ndarray
    cost: float
    generation: int                 # generations completed
    evaluations: int                # rollouts run (all scenarios)
    elapsed_s: float
    interrupted: bool = False
    history: list = field(default_factory=list)     # best cost per generation
    aborted: int = 0                # rollouts stopped early (could not survive)
    unstable: int = 0               # gain sets refused by the sample-rate check (not rolled out)
    side_by_side: int = 1           # GAs run in lockstep with this one (tune_many), elapsed_s is their whole run


def _to_gains(x):
    return 10.0 ** np.asarray(x, dtype=float)


def make_algorithm(settings: TuningSettings, lo, hi):
    """The pymoo algorithm object for settings.algorithm (operators as the module docstring names them)."""
    pop = settings.population
    if settings.algorithm == "ga":
        from pymoo.algorithms.soo.nonconvex.ga import GA
        from pymoo.operators.crossover.sbx import SBX
        from pymoo.operators.mutation.pm import PM
        from pymoo.operators.sampling.rnd import FloatRandomSampling
        elites = max(1, int(round(0.05 * pop)))
        return GA(pop_size=pop, sampling=FloatRandomSampling(), crossover=SBX(prob=0.9, eta=15),
                  mutation=PM(eta=20), eliminate_duplicates=True, n_offsprings=pop - elites)
    if settings.algorithm == "de":
        from pymoo.algorithms.soo.nonconvex.de import DE
        return DE(pop_size=pop, variant="DE/rand/1/bin", CR=0.9, F=0.8)
    from pymoo.algorithms.soo.nonconvex.cmaes import CMAES
    return CMAES(x0=0.5 * (lo + hi), sigma=0.25, pop_size=pop, restarts=0, tolfun=0.0, tolx=0.0)


def tune(task: StepTask, settings: TuningSettings, progress=None, stop=None) -> TuningResult:
    """Run the GA. `progress(GenerationReport)` after every generation; `stop()` -> True ends the run after the
    current generation (interrupted = True). KeyboardInterrupt during a generation also ends it with the best
    so far. Returns the best gains found."""
    return tune_many(task, [settings], [progress], stop)[0]


SHARED_SETTINGS = ("population", "payloads", "integrator", "engine", "threads", "cluster", "stability_constraint",
                   "stable_everywhere")
"""What the GAs of one `tune_many` call share (their rollouts go to the same evaluators)."""


class _Member:
    """One GA of `tune_many`: its pymoo algorithm and problem, its counters and its best so far."""

    def __init__(self, settings: TuningSettings, cost_fn: CostFunction, progress):
        from pymoo.core.problem import Problem
        check_settings(settings)
        self.settings, self.progress = settings, progress
        n = 4
        self.lo = np.log10([settings.bounds_kp[0]] * n + [settings.bounds_kd[0]] * n)
        self.hi = np.log10([settings.bounds_kp[1]] * n + [settings.bounds_kd[1]] * n)
        self.rolled = None              # (x, cost) of the batch rolled out for this GA's last ask
        member = self

        class _Problem(Problem):
            def __init__(self):
                super().__init__(n_var=2 * n, n_obj=1, xl=member.lo, xu=member.hi)

            def _evaluate(self, x, out, *args, **kwargs):
                if member.rolled is not None and np.array_equal(member.rolled[0], x):
                    cost = member.rolled[1]
                else:                   # pymoo asked for other points than the batch: roll them out alone
                    cost = cost_fn.costs([(settings.criterion, member.gains(x), None)])[0]
                    member.count(cost_fn.part_counts[0])
                out["F"] = cost[:, None]

        self.problem = _Problem()
        self.algorithm = make_algorithm(settings, self.lo, self.hi)
        self.algorithm.setup(self.problem, termination=("n_gen", settings.generations), seed=int(settings.seed),
                             verbose=False)
        self.best_x, self.best_f, self.done, self.history = None, math.inf, 0, []
        self.rollouts = self.aborted = self.unstable = 0
        self.interrupted = False

    def gains(self, x):
        return _to_gains(np.clip(x, self.lo, self.hi))

    def count(self, counts):
        self.rollouts += counts[0]
        self.aborted += counts[1]
        self.unstable += counts[2]

    def threshold(self):
        """Early abort, exact for the GA: survival keeps the best `population` of parents and offspring, so an
        offspring whose running cost (a lower bound: every integrand >= 0) passes the worst parent's cost can
        never survive — its rollout stops there and its cost is reported as that partial value. Gains and costs of
        the run are the same as without it (test_tuner.py), only faster."""
        s = self.settings
        if s.algorithm == "ga" and s.early_abort and self.algorithm.pop is not None:
            return float(np.max(self.algorithm.pop.get("F")[:, 0]))
        return None

    def told(self, start):
        """After a generation: the best so far, its history and the progress line."""
        self.done += 1
        opt = self.algorithm.opt[0]
        if opt.F[0] < self.best_f:
            self.best_x, self.best_f = np.array(opt.X, dtype=float), float(opt.F[0])
        self.history.append(self.best_f)
        if self.progress is not None:
            costs = self.algorithm.pop.get("F")[:, 0]
            self.progress(GenerationReport(self.done, self.settings.generations, self.best_f,
                                           float(np.median(costs)), time.perf_counter() - start, self.rollouts))

    def result(self, elapsed, side_by_side):
        n = 4
        gains = self.gains(self.best_x)
        return TuningResult(self.settings, gains[:n], gains[n:], self.best_f, self.done, self.rollouts, elapsed,
                            self.interrupted, self.history, self.aborted, self.unstable, side_by_side)


def tune_many(task: StepTask, settings: list, progress: list | None = None, stop=None) -> list:
    """Several GAs on one task side by side (`omx_tuner --all`: the five criteria), in lockstep: each generation
    every GA's offspring are rolled out in one call (`CostFunction.costs`: one sample-rate check, one kernel call
    whose arms each watch their own GA's criterion for the early abort). Wider chunks and one call for the five
    populations keep both cores busy; each GA's gains, costs and history are those of its own `tune` run (pymoo
    draws from each algorithm's own seeded generator, a rollout does not depend on the other arms of its call;
    test_tuner.py). settings: one TuningSettings per GA, equal in SHARED_SETTINGS; progress: a callback per GA (or
    None); stop, KeyboardInterrupt: as `tune`, for every GA. Returns one TuningResult per GA, in order; elapsed
    is the whole run's."""
    if not settings:
        raise ValueError("tune_many needs at least one TuningSettings")
    for other in settings[1:]:
        differ = [name for name in SHARED_SETTINGS if getattr(other, name) != getattr(settings[0], name)]
        if differ:
            raise ValueError(f"GAs tuned side by side must share {', '.join(differ)}")
    for s in settings:
        check_settings(s)
    progress = list(progress) if progress is not None else [None] * len(settings)
    cost_fn = CostFunction(task, settings[0])
    try:
        members = [_Member(s, cost_fn, p) for s, p in zip(settings, progress)]
        start = time.perf_counter()
        _lockstep(members, cost_fn, stop, start)
        elapsed = time.perf_counter() - start
    finally:
        cost_fn.close()
    if any(m.best_x is None for m in members):
        raise KeyboardInterrupt("interrupted before the first generation finished")
    return [m.result(elapsed, len(members)) for m in members]


def _lockstep(members, cost_fn, stop, start):
    """The generation loop of `tune_many`: pymoo's `Algorithm.next` (infill, evaluate, advance) for every GA, with
    the evaluations of one generation in one `CostFunction.costs` call."""
    try:
        while True:
            live = [m for m in members if m.algorithm.has_next()]
            if not live:
                return
            asked = [(m, m.threshold(), m.algorithm.infill()) for m in live]
            batch = [(m, above, infills) for m, above, infills in asked if infills is not None]
            costs = cost_fn.costs([(m.settings.criterion, m.gains(infills.get("X")), above)
                                   for m, above, infills in batch]) if batch else []
            for (m, _, infills), cost, counts in zip(batch, costs, cost_fn.part_counts):
                m.rolled = (infills.get("X"), cost)
                m.count(counts)
            for m, _, infills in asked:
                if infills is not None:
                    m.algorithm.evaluator.eval(m.problem, infills, algorithm=m.algorithm)
                    m.algorithm.advance(infills=infills)
                else:
                    m.algorithm.advance()
                m.rolled = None
                m.told(start)
            if stop is not None and stop():
                for m in members:
                    m.interrupted = m.algorithm.has_next()
                return
    except KeyboardInterrupt:
        for m in members:
            m.interrupted = m.done < m.settings.generations
