"""Templates evolved for learnability (``cnn=evolved``): CMA-ES over the five numbers of the
Turing region, scored by the whole protocol's outcome.

The fitness of a candidate template set is what a robot perceiving with it learns: phases 1
and 2 of paper §3 from scratch (the RF, eqs. (3)-(6), then the motor map from DRF, eq. (7)) on
the training arena, then the frozen robot's normalised targets score
(``neffer.evaluation.scores``: 0 the reflexes alone, 1 the hand-designed controller) on
procedural *training layouts*. Each generation:

1. CMA-ES (the ``cmaes`` library: a well-kept implementation of Hansen's CMA-ES with ask/tell)
   asks ``popsize`` points ``theta`` (5,), which the map of the Turing region
   (``neffer.perception.region_scalars``) takes onto Turing scalars inside the box about the
   hand-set ones: every candidate meets the Turing conditions 1-4 and settles;
2. the candidates x ``seeds`` robots learn as **one lockstep batch** (one
   ``neffer.protocol.Experiment``, its RD-CNN a ``TemplateBank`` indexed by robot); the
   robots of one seed meet the same random numbers whatever their candidate (common random
   numbers: the difference between two candidates is their templates, not their luck);
3. the trained robots, frozen, run the training layouts and the validation layouts in one
   ``neffer.evaluation.run_suite`` batch, beside the reference robots of each seed (reflex-only
   and designed, which read nothing a run learns); CMA-ES is told the training-layout score.

Generation 0 also runs the hand-set templates (the search's start, the CMA-ES mean). The
selected templates are chosen on the **validation layouts** among each generation's best on
the training layouts (choosing among all candidates on validation would select validation
noise); neither layout set meets the evaluation suite's seeds (checked when a config is
built), on which the run's own seeds are scored once, at the end, as in every arm.

A generation's training checkpoints like any run (its folder under ``evolution/``), and the
search's state (the CMA-ES object, the log, the candidates asked) is saved after each ask and
each tell: an interrupted search resumes where it stopped, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neffer._checks import check_float, check_int
from neffer.evaluation.runner import Entrant, run_suite
from neffer.evaluation.scores import normalise
from neffer.evaluation.suite import DEFAULT_LEVELS, Episode, SuiteConfig, build_suite
from neffer.perception import RDCNN, TemplateBank, region_scalars, region_theta
from neffer.perception.turing import SCALARS, read_turing
from neffer.protocol import Experiment
from neffer.protocol.checkpoint import CHECKPOINT

__all__ = ["EvolutionConfig", "Evolution", "EvolutionResult"]

FOLDER = "evolution"
"""The search's folder in its run's directory."""
STATE = "state.pkl"
"""The search's saved state, in its folder."""


@dataclass(frozen=True)
class EvolutionConfig:
    """The ``cnn.evolution`` options: the search's size and its layouts."""

    popsize: int = 8
    """CMA-ES candidates per generation, at least 4 (its default for 5 numbers is 8)."""
    generations: int = 6
    """Generations of the search."""
    seeds: int = 2
    """Robots per candidate, of streams ``first_stream .. first_stream + seeds - 1``, the same
    for every candidate (common random numbers)."""
    first_stream: int = 2**20
    """The robots' first stream seed: above every run seed a sweep uses (a run whose seeds
    meet the streams is refused), so the templates are not chosen on the learning noise of
    the seeds they are reported on."""
    sigma: float = 1.0
    """CMA-ES's initial step, in the region's unconstrained units (1 moves a coordinate by
    about a quarter of its box's log width)."""
    layouts: int = 2
    """Training layouts per level (``neffer.evaluation.DEFAULT_LEVELS``: easy and hard)."""
    validation_layouts: int = 2
    """Validation layouts per level."""
    starts: int = 1
    """Start poses per layout."""
    iterations: int = 1000
    """Iterations of each frozen episode."""
    first_seed: int = 2**32
    """The training layouts' first seed; the validation layouts' seeds start at
    ``first_seed + 2**20``. Both above the training draws' seeds and apart from the
    evaluation suite's (``eval.first_seed``, default 2**31)."""

    def __post_init__(self) -> None:
        own = "EvolutionConfig"
        check_int(own, "popsize", self.popsize, 4, 1000)  # CMA-ES needs 2 parents
        check_int(own, "generations", self.generations, 1, 10**4)
        check_int(own, "seeds", self.seeds, 1, 1000)
        check_int(own, "first_stream", self.first_stream, 0, 2**62)
        check_float(own, "sigma", self.sigma, 1e-6, 100.0)
        check_int(own, "layouts", self.layouts, 1, 10**3)
        check_int(own, "validation_layouts", self.validation_layouts, 1, 10**3)
        check_int(own, "starts", self.starts, 1, 64)
        check_int(own, "iterations", self.iterations, 1, 10**7)
        check_int(own, "first_seed", self.first_seed, 2**31, 2**62)

    @property
    def streams(self) -> list[int]:
        """The stream seeds of each candidate's robots."""
        return list(range(self.first_stream, self.first_stream + self.seeds))

    def suites(self) -> tuple[SuiteConfig, SuiteConfig]:
        """The training and the validation layouts, as suites without named arenas."""
        kw = {"iterations": self.iterations, "starts": self.starts, "arenas": (),
              "levels": {k: dict(v) for k, v in DEFAULT_LEVELS.items()}}
        return (SuiteConfig(name="evolution_training", layouts=self.layouts,
                            first_seed=self.first_seed, **kw),
                SuiteConfig(name="evolution_validation", layouts=self.validation_layouts,
                            first_seed=self.first_seed + 2**20, **kw))

    @staticmethod
    def require_cmaes() -> Any:
        """The ``cmaes`` module, or an ImportError that names the extra that has it."""
        try:
            import cmaes
        except ImportError as exc:  # an optional dependency: say which extra has it
            raise ImportError("cnn=evolved needs cmaes: pip install 'neffer[study]'") from exc
        return cmaes

    def check_apart(self, seeds: list[int], suite: SuiteConfig) -> None:
        """Raise ValueError where a run seed is one of the search's streams, or the
        evaluation suite's layout seeds meet the search's layouts' seeds."""
        met = sorted(set(seeds) & set(self.streams))
        if met:
            raise ValueError(f"cnn.evolution.first_stream: the run's seeds {met} are streams "
                             f"of the search ({self.first_stream}..{self.streams[-1]}); move "
                             f"first_stream or the seeds apart")
        if not suite.layouts:
            return
        lo, hi = _seed_span(suite)
        for s in self.suites():
            a, b = _seed_span(s)
            if a < hi and lo < b:
                raise ValueError(f"cnn.evolution.first_seed: the {s.name} layouts' seeds "
                                 f"{a}..{b - 1} meet the evaluation suite's {lo}..{hi - 1}; "
                                 f"move cnn.evolution.first_seed or eval.first_seed apart")


def _seed_span(suite: SuiteConfig) -> tuple[int, int]:
    """The layout seeds a suite may draw (each level passes over at most 50 seeds)."""
    return suite.first_seed, suite.first_seed + (suite.layouts + 50) * len(suite.levels)


@dataclass
class EvolutionResult:
    """What the search found: the selected scalars (5,) and every candidate's record."""

    scalars: list[float]
    """The selected (mu, eps, s, D1, D2)."""
    selected: dict[str, Any]
    """The selected candidate's record."""
    candidates: list[dict[str, Any]]
    """Per candidate: ``generation``, ``index`` (``"handset"`` for the start), ``theta``, the
    five scalars, ``fitness`` (training layouts), ``validation`` and ``best_of_generation``."""
    robot_iterations: int
    """Robot iterations the search's training and evaluation ran."""
    wall_time_s: float

    def describe(self) -> dict[str, Any]:
        """For the run's summary (without the per-candidate records)."""
        gens = sorted({c["generation"] for c in self.candidates})
        return {"method": "evolved", "parametrisation": "region", "sampler": "cmaes CMA-ES",
                "selected": self.selected, "generations": len(gens),
                "candidates": len(self.candidates), "robot_iterations": self.robot_iterations,
                "wall_time_s": self.wall_time_s,
                "best_fitness_per_generation": [
                    max(c["fitness"] for c in self.candidates if c["generation"] == g)
                    for g in gens]}


class Evolution:
    """The CMA-ES search of ``cnn=evolved`` for a run built from ``parts``
    (:class:`~neffer.config.Components`; its ``net`` gives the start and the region's
    reference, its protocol, world, arena and settle options are the candidates').

    Args:
        parts: the run's components.
        config: the :class:`EvolutionConfig`.
        seed: CMA-ES's seed.
        run_dir: the search's folder (None: nothing saved, no resume).
        progress_bar: the generations' training bars.
        report: called with a line after each generation (default: nothing).
    """

    def __init__(self, parts: Any, config: EvolutionConfig, *, seed: int = 0,
                 run_dir: str | Path | None = None, progress_bar: bool = False,
                 report: Callable[[str], None] | None = None) -> None:
        self.parts, self.config, self.seed = parts, config, int(seed)
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.progress_bar = progress_bar
        self.report = report or (lambda line: None)
        self.reference = read_turing(parts.net.A, parts.net.z, owner="cnn=evolved").tensor()
        self.theta0 = region_theta(self.reference, self.reference).numpy()
        """The start (the hand-set templates) in the region's unconstrained units."""
        self.episodes = episodes_of(config, parts.world)
        # learner only, nothing evaluated by the protocol: the suite below scores them
        self.protocol = dataclasses.replace(parts.protocol, control=False, designed=False,
                                            eval_iterations=0, eval_arenas=())

    # ------------------------------------------------------------------------ the search
    def run(self, *, resume: bool = False) -> EvolutionResult:
        """Run (or resume) the search to its end; return the :class:`EvolutionResult`."""
        import time

        CMA = self.config.require_cmaes().CMA
        state = self._load() if resume else None
        if state is None:
            state = {"cma": CMA(mean=self.theta0, sigma=self.config.sigma, seed=self.seed,
                                population_size=self.config.popsize),
                     "generation": 0, "pending": None, "candidates": [],
                     "robot_iterations": 0, "wall_time_s": 0.0}
        cfg = self.config
        while state["generation"] < cfg.generations:
            t0 = time.perf_counter()
            g = state["generation"]
            if state["pending"] is None:
                # a seed per generation: the pickled CMA object does not keep its generator
                state["cma"].reseed_rng(int(np.random.SeedSequence([self.seed, g])
                                            .generate_state(1)[0]))
                state["pending"] = [state["cma"].ask() for _ in range(cfg.popsize)]
                self._save(state)
            thetas = [np.asarray(t, dtype=np.float64) for t in state["pending"]]
            # the start is scored beside the first generation's candidates
            records, iterations = self.score_generation(thetas, g, start=g == 0)
            state["cma"].tell([(t, -r["fitness"]) for t, r in
                               zip(thetas, records[:cfg.popsize], strict=True)])
            best = max(records, key=lambda r: r["fitness"])
            best["best_of_generation"] = True
            state["candidates"] += records
            state["robot_iterations"] += iterations
            state["wall_time_s"] += time.perf_counter() - t0
            state["generation"] = g + 1
            state["pending"] = None
            self._save(state)
            self.report(f"evolution: generation {g + 1}/{cfg.generations}: best fitness "
                        f"{best['fitness']:+.3f} (validation {best['validation']:+.3f}), "
                        f"mean {np.mean([r['fitness'] for r in records]):+.3f}, "
                        f"{time.perf_counter() - t0:.0f} s")
        chosen = max((c for c in state["candidates"] if c["best_of_generation"]),
                     key=lambda c: c["validation"])
        return EvolutionResult(scalars=list(chosen["scalars"]), selected=dict(chosen),
                               candidates=[dict(c) for c in state["candidates"]],
                               robot_iterations=state["robot_iterations"],
                               wall_time_s=state["wall_time_s"])

    def net(self, scalars: list[float]) -> RDCNN:
        """The RD-CNN of Turing scalars ``scalars`` on the run's grid and dtype."""
        net = self.parts.net
        return RDCNN.from_turing(*scalars, size=net.size).to(net.dtype)

    # -------------------------------------------------------------------- one generation
    def score_generation(self, thetas: list[np.ndarray], g: int = 0, *, start: bool = False
                         ) -> tuple[list[dict[str, Any]], int]:
        """Train the candidates ``thetas`` (each (5,), in the region's unconstrained units)
        x ``seeds`` robots in one lockstep batch, then score them, frozen, on the training
        and validation layouts: one record per candidate (``fitness``, ``validation``, the
        scalars), and the robot iterations run. ``g``: the generation (its folder);
        ``start``: the hand-set start as one candidate more, the last (index
        ``"handset"``)."""
        cfg, parts = self.config, self.parts
        scalars = [region_scalars(torch.as_tensor(t), self.reference) for t in thetas]
        index: list[int | str] = list(range(len(thetas)))
        if start:  # the reference itself, not its round trip through the map
            thetas, scalars = [*thetas, self.theta0], [*scalars, self.reference]
            index.append("handset")
        nets = [self.net(s.tolist()) for s in scalars]
        n_s = cfg.seeds
        bank = TemplateBank(nets, torch.arange(len(nets)).repeat_interleave(n_s))
        gen_parts = dataclasses.replace(parts, net=bank, tuning=None, protocol=self.protocol)
        run_dir = None if self.run_dir is None else self.run_dir / f"generation_{g}"
        exp = Experiment(make_agent=gen_parts.make_agent, world_config=parts.world,
                         layout=parts.layout, eval_layouts={},
                         seeds=list(range(len(nets) * n_s)), streams=cfg.streams * len(nets),
                         protocol=self.protocol, run_dir=run_dir,
                         fingerprint={"evolution_generation": g,
                                      "candidates": [t.tolist() for t in thetas],
                                      "config": dataclasses.asdict(cfg)},
                         pruned=parts.pruned)
        resume = run_dir is not None and (run_dir / CHECKPOINT).is_file()
        exp.run(resume=resume, progress_bar=self.progress_bar)
        train_iterations = int(exp.progress.end.sum())

        streams = cfg.streams
        policy = exp.agent.learner_policy
        entrants = [Entrant(f"c{p}", streams[s], p * n_s + s, policy)
                    for p in range(len(nets)) for s in range(n_s)]
        entrants += [Entrant(role, stream, None, pol) for role, pol in
                     (("control", None), ("designed", "designed")) for stream in streams]
        episodes = self.episodes["training"] + self.episodes["validation"]
        evaluation = run_suite(gen_parts.make_agent, entrants, episodes, parts.world,
                               trained=exp.agent, pruned=exp.progress.pruned)
        n_train = len(self.episodes["training"])
        split = {"training": [], "validation": []}
        for k, rec in enumerate(evaluation.records):
            split["training" if k % len(episodes) < n_train else "validation"].append(rec)
        score = {name: _candidate_scores(recs, len(nets)) for name, recs in split.items()}
        records = [{"generation": g, "index": index[p], "theta": thetas[p].tolist(),
                    **dict(zip(SCALARS, scalars[p].tolist(), strict=True)),
                    "scalars": scalars[p].tolist(),
                    "fitness": score["training"][p], "validation": score["validation"][p],
                    "best_of_generation": False} for p in range(len(nets))]
        eval_iterations = len(entrants) * sum(ep.iterations for ep in episodes)
        return records, train_iterations + eval_iterations

    # ------------------------------------------------------------------------ its state
    def _save(self, state: dict[str, Any]) -> None:
        if self.run_dir is None:
            return
        self.run_dir.mkdir(parents=True, exist_ok=True)
        tmp = self.run_dir / (STATE + ".tmp")
        with open(tmp, "wb") as fh:
            pickle.dump({"config": dataclasses.asdict(self.config), "seed": self.seed,
                         "reference": self.reference.tolist(), **state}, fh)
        os.replace(tmp, self.run_dir / STATE)  # a crash mid-write keeps the previous state

    def _load(self) -> dict[str, Any] | None:
        path = None if self.run_dir is None else self.run_dir / STATE
        if path is None or not path.is_file():
            return None
        with open(path, "rb") as fh:
            state = pickle.load(fh)
        saved = (state.pop("config"), state.pop("seed"), state.pop("reference"))
        if saved != (dataclasses.asdict(self.config), self.seed, self.reference.tolist()):
            raise ValueError(f"{path}: the saved search has other options (cnn.evolution, the "
                             f"seed or the starting templates) than this run's")
        return state


def _no_arena(name: str) -> Any:
    raise ValueError(f"the evolution's layouts are procedural; no named arena {name!r}")


def _candidate_scores(records: list[dict[str, Any]], n: int) -> list[float]:
    """Each candidate's mean normalised targets score over its seeds and layouts."""
    scores = normalise(records)["scores"]
    out = []
    for p in range(n):
        vals = [s["targets_score"] for s in scores
                if s["agent"] == f"c{p}" and s["targets_score"] is not None]
        out.append(float(np.mean(vals)) if vals else -math.inf)
    return out


def episodes_of(config: EvolutionConfig, world: Any) -> dict[str, list[Episode]]:
    """The training and validation episodes of ``config`` in ``world``."""
    train, validation = config.suites()
    return {"training": build_suite(train, world, _no_arena),
            "validation": build_suite(validation, world, _no_arena)}
