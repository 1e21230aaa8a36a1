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

    def evaluate(self, kp, kd, record=False, above=None):
        """(cost (P,), per-scenario costs (S, P), per-scenario Rollouts list). `above`: cost threshold beyond
        which a rollout may stop early (its cost is then a partial value, still above the threshold)."""
        from .cluster import ClusterEvaluator
        from .rollout import FastRollout
        crit = CRITERIA[self.settings.criterion]
        results = [ev(kp, kd, record=record, abort_index=crit, abort_above=above)
                   if isinstance(ev, (FastRollout, ClusterEvaluator)) and above is not None
                   else ev(kp, kd, record=record)
                   for ev in self.evaluators]
        self.rollouts += len(np.atleast_2d(kp)) * len(results)
        per = np.array([cost_of(r.indices, self.settings.criterion, self.settings.rho) for r in results])
        self.last_scenarios = per
        return per.max(axis=0), per, results

    def __call__(self, gains, above=None):
        """The GA's cost of gains (P, 2n): gain sets the controller's sample-rate check calls unstable (at the
        step's poses, settings.stability_constraint) cost UNSTABLE·ρ without a rollout; the others their
        rollout cost."""
        gains = np.atleast_2d(gains)
        n = gains.shape[1] // 2
        cost = np.empty(len(gains))
        run = np.ones(len(gains), dtype=bool)
        if self.check is not None:
            radius = self.check.radius(gains[:, :n], gains[:, n:])
            run = radius < 1.0
            cost[~run] = UNSTABLE * radius[~run]
            self.unstable += int(np.count_nonzero(~run))
        if np.any(run):
            above_run = None if above is None else np.broadcast_to(above, (len(gains),))[run]
            cost[run], _, results = self.evaluate(gains[run, :n], gains[run, n:], above=above_run)
            self.aborted += int(sum(np.count_nonzero(r.indices.get("aborted", False)) for r in results))
        return cost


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
    check_settings(settings)
    from pymoo.core.problem import Problem

    cost_fn = CostFunction(task, settings)
    n = 4
    lo = np.log10([settings.bounds_kp[0]] * n + [settings.bounds_kd[0]] * n)
    hi = np.log10([settings.bounds_kp[1]] * n + [settings.bounds_kd[1]] * n)

    class _Problem(Problem):
        def __init__(self):
            super().__init__(n_var=2 * n, n_obj=1, xl=lo, xu=hi)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = cost_fn(_to_gains(np.clip(x, lo, hi)), above=state["above"])[:, None]

    # Early abort, exact for the GA: survival keeps the best `population` of parents and offspring, so an
    # offspring whose running cost (a lower bound: every integrand >= 0) passes the worst parent's cost can never
    # survive — its rollout stops there and its cost is reported as that partial value. Gains and costs of the
    # run are the same as without it (test_tuner.py), only faster.
    state = {"above": None}

    algorithm = make_algorithm(settings, lo, hi)
    algorithm.setup(_Problem(), termination=("n_gen", settings.generations), seed=int(settings.seed),
                    verbose=False)
    start = time.perf_counter()
    best_x, best_f, done, history, interrupted = None, math.inf, 0, [], False
    try:
        best_x, best_f, done, history, interrupted = _generations(algorithm, settings, state, cost_fn, progress,
                                                                  stop, start)
    finally:
        cost_fn.close()
    if best_x is None:
        raise KeyboardInterrupt("interrupted before the first generation finished")
    gains = _to_gains(np.clip(best_x, lo, hi))
    return TuningResult(settings, gains[:n], gains[n:], best_f, done, cost_fn.rollouts,
                        time.perf_counter() - start, interrupted, history, cost_fn.aborted,
                        cost_fn.unstable)


def _generations(algorithm, settings, state, cost_fn, progress, stop, start):
    """The GA's generation loop: (best x, best cost, generations done, best-cost history, interrupted)."""
    best_x, best_f, done, history, interrupted = None, math.inf, 0, [], False
    try:
        while algorithm.has_next():
            if settings.algorithm == "ga" and settings.early_abort and algorithm.pop is not None:
                state["above"] = float(np.max(algorithm.pop.get("F")[:, 0]))
            algorithm.next()
            done += 1
            opt = algorithm.opt[0]
            if opt.F[0] < best_f:
                best_x, best_f = np.array(opt.X, dtype=float), float(opt.F[0])
            history.append(best_f)
            if progress is not None:
                costs = algorithm.pop.get("F")[:, 0]
                progress(GenerationReport(done, settings.generations, best_f, float(np.median(costs)),
                                          time.perf_counter() - start, cost_fn.rollouts))
            if stop is not None and stop() and algorithm.has_next():
                interrupted = True
                break
    except KeyboardInterrupt:
        interrupted = True
    return best_x, best_f, done, history, interrupted
