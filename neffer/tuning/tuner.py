"""The tuner: gradient steps on the RD-CNN's templates during phase 2 (``cnn=tuned``).

Phase 2 is where tuning runs (not a phase of its own): it is where the motor map acts and DRF
rates its actions, which is what every objective learns from, and tuning while the motor map
learns lets the two adapt to each other over the same budget of robot iterations as the
hand-set arm. Every ``every`` iterations, once the replay buffer holds ``min_samples``
entries, one optimizer step (Adam):

1. draw ``batch_size`` entries ``(x0, u, DRF)`` from the replay buffer;
2. settle ``x0`` with the current templates, differentiably (``settle(net, x0)`` with the
   configured ``grad`` mode);
3. leave out the samples that did not settle and those that settled on an *unstable*
   equilibrium (``Settled.stable``: the all-zero input is the uniform state, an exact but
   unstable equilibrium whose derivative means nothing): both are counted and logged (for an
   objective with noisy copies, ``objective=probe``, a sample whose copy does not settle on a
   stable equilibrium is left out and counted as unstable too);
4. the objective (``neffer.tuning.objectives``) on the features of the rest, plus
   ``turing_penalty`` times the parametrisation's penalty (the Turing conditions, for
   ``parametrisation=turing``);
5. the gradient reaches the templates ``A``, ``z`` of the RD-CNN and, by the chain rule, the
   parametrisation's parameters; the step's new templates are written back into the RD-CNN;
6. the settle guard: ``guard_samples`` of the batch are settled with the new templates, and
   the step is undone (parameters and Adam's moments) where fewer of them settle, or they
   settle much slower, than they do with the starting templates. Without it,
   tuning walks into templates that satisfy the Turing conditions but whose patterns no
   longer settle by ``t_max``; there the loss has no samples, the gradient is 0 and the
   templates stay stuck (docs/tuning.md).

Each step logs its loss, the samples used and left out, the growing modes of the linear
region, the settle time, the pattern vocabulary of the batch and the Turing scalars.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import torch
from torch import nn

from neffer.perception import RDCNN
from neffer.perception.features import feature_dim, pattern_feature
from neffer.perception.settle import settle
from neffer.tuning.objectives import OBJECTIVES
from neffer.tuning.parametrisation import PARAMETRISATIONS, unstable_modes
from neffer.tuning.replay import ReplayBuffer

__all__ = ["PolicyOptions", "ReadoutOptions", "Tuner", "TuningConfig", "save_templates",
           "load_templates"]


@dataclass(frozen=True)
class PolicyOptions:
    """Options of ``objective=policy`` (:class:`~neffer.tuning.PolicyObjective`)."""

    temperature: float = 1.0
    min_spread: float = 1.0


@dataclass(frozen=True)
class ReadoutOptions:
    """Options of ``objective=readout`` (:class:`~neffer.tuning.ReadoutObjective`)."""

    hidden: int = 32


@dataclass(frozen=True)
class ProbeOptions:
    """Options of ``objective=probe`` (:class:`~neffer.tuning.ProbeObjective`)."""

    basin: float = 1.0
    noise: float = 0.02


@dataclass(frozen=True)
class TuningConfig:
    """The ``tuning`` options of ``cnn=tuned`` (the gradient mode is ``perception.settle.grad``).

    Raises ``ValueError`` naming the field and its range on a bad value.
    """

    parametrisation: str = "turing"
    """``turing`` (the five scalars, a penalty for the regime), ``region`` (the five scalars
    through the map of the Turing region: Turing templates by construction) or ``full`` (A
    and z)."""
    objective: str = "policy"
    """``policy`` (DRF-weighted likelihood of the actions), ``readout`` (predict DRF) or
    ``probe`` (keep what the navigator needs in the pattern, and keep it under noise)."""
    lr: float = 0.003
    """Adam's learning rate."""
    every: int = 100
    """Iterations of phase 2 between two steps (200 steps in the default 20000)."""
    batch_size: int = 256
    """Replay entries per step."""
    capacity: int = 4096
    """Replay buffer size (newest kept)."""
    min_samples: int = 128
    """Entries the buffer must hold before the first step."""
    turing_penalty: float = 10.0
    """Weight of the Turing-regime penalty (0: none; ``full`` has no penalty)."""
    guard_samples: int = 32
    """Samples of the step's batch settled again with the new templates (0: no guard)."""
    min_settled: float = 0.95
    """A step is undone when the fraction of the guard samples that settle falls below
    ``min_settled`` times the fraction that settle with the starting templates (the Turing
    conditions can hold where patterns no longer settle by ``t_max``, and there the loss has
    no samples left)."""
    max_settle_growth: float = 1.25
    """A step is also undone when the guard samples' mean settle time exceeds this many times
    their mean settle time with the starting templates (a default chosen to bound what tuning
    adds to every later settle of the loop: docs/tuning.md measures it; ``inf``: no bound)."""
    policy: PolicyOptions = field(default_factory=PolicyOptions)
    readout: ReadoutOptions = field(default_factory=ReadoutOptions)
    probe: ProbeOptions = field(default_factory=ProbeOptions)

    def __post_init__(self) -> None:
        for name, reg in (("parametrisation", PARAMETRISATIONS), ("objective", OBJECTIVES)):
            if getattr(self, name) not in reg:
                raise ValueError(f"tuning.{name} must be one of {tuple(reg)}, "
                                 f"got {getattr(self, name)!r}")
        for name, lo in (("every", 1), ("batch_size", 1), ("capacity", 1), ("min_samples", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"tuning.{name} must be an int >= {lo}, got {v!r}")
        if isinstance(self.guard_samples, bool) or not isinstance(self.guard_samples, int) or \
                self.guard_samples < 0:
            raise ValueError(f"tuning.guard_samples must be an int >= 0, "
                             f"got {self.guard_samples!r}")
        if not (isinstance(self.max_settle_growth, (int, float))
                and self.max_settle_growth >= 1):
            raise ValueError(f"tuning.max_settle_growth must be a number >= 1 (or .inf), "
                             f"got {self.max_settle_growth!r}")
        if not (isinstance(self.min_settled, (int, float)) and 0 <= self.min_settled <= 1):
            raise ValueError(f"tuning.min_settled must be a number in [0, 1], "
                             f"got {self.min_settled!r}")
        for name in ("lr", "turing_penalty"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0) or (
                    name == "lr" and v == 0):
                raise ValueError(f"tuning.{name} must be a finite number "
                                 f"{'> 0' if name == 'lr' else '>= 0'}, got {v!r}")
        if self.min_samples > self.capacity:
            raise ValueError(f"tuning.min_samples ({self.min_samples}) must be <= "
                             f"tuning.capacity ({self.capacity})")
        for name, cls in (("policy", PolicyOptions), ("readout", ReadoutOptions),
                          ("probe", ProbeOptions)):
            v = getattr(self, name)
            if isinstance(v, dict):
                object.__setattr__(self, name, cls(**v))


class Tuner(nn.Module):
    """Gradient tuning of ``net``'s templates from one robot's replay buffer.

    Args:
        net: the RD-CNN whose templates are tuned (written in place after each step).
        config: :class:`TuningConfig`.
        feature: what the motor map reads (``neffer.perception.features``); ``"output"`` is
            refused, its gradient at saturated cells being exactly 0.
        settle: keyword arguments of ``settle(net, x0)`` (the run's ``perception.settle``).
        seed: seeds the replay sampling (and the readout's initial weights).
        robot: the robot of the batch whose motor map and actions tune the templates (the
            loop records only its actions).
        cells: the afferent cells of the robot's CSs, where they are not the paper's (the
            probe objective reads its labels from them).
    """

    def __init__(self, net: RDCNN, config: TuningConfig, *, feature: str,
                 settle: dict[str, Any], seed: int = 0, robot: int = 0,
                 cells: dict[str, Any] | None = None) -> None:
        super().__init__()
        if feature == "output":
            raise ValueError("cnn=tuned needs a differentiable feature: perception.feature must "
                             "be 'state' or 'tanh' (the first-layer output settles saturated, "
                             "its gradient is 0)")
        self.net, self.config, self.feature, self.robot = net, config, feature, robot
        self.iterations = 0  # phase-2 iterations of the tuned robot seen by tick()
        # the tuned robot's last motor-map action (x0 (1, 2, N, N), u (1, 2)), to be rated
        self._pending: tuple[torch.Tensor, torch.Tensor] | None = None
        # the guard's reference: the RD-CNN with the starting templates (never tuned)
        self.start_net = copy.deepcopy(net).requires_grad_(False)
        self.settle_kwargs = {**settle, "on_unsettled": "ignore"}  # counted, not warned
        self.param = PARAMETRISATIONS[config.parametrisation](net)
        dim = feature_dim(feature, net.size)
        opts = asdict(getattr(config, config.objective))
        if config.objective == "probe":  # its labels are read off the afferent cells
            opts.update(size=net.size, cells=cells)
        self.generator = torch.Generator().manual_seed(seed)
        self.objective = OBJECTIVES[config.objective](dim, generator=self.generator, **opts)
        self.replay = ReplayBuffer(config.capacity, net.size)
        params = list(self.param.parameters()) + list(self.objective.parameters())
        self.optimizer = torch.optim.Adam(params, lr=config.lr)
        self.log: list[dict[str, float]] = []
        self.totals = {"steps": 0, "samples": 0, "unsettled": 0, "unstable": 0, "undone": 0}
        self._write()

    # ------------------------------------------------------------------ data
    def observe(self, it: Any, motor_map: Any) -> dict[str, float] | None:
        """Take what tuning needs from one loop :class:`~neffer.loop.Iteration`: the tuned
        robot's motor-map action of the previous iteration with the DRF that rated it
        (:meth:`record`), then, where the robot learns its motor map (phase 2), one
        :meth:`tick` with its ``motor_map``. Returns the step's log entry, or None."""
        r = self.robot
        if bool(it.mm_rated[r]) and self._pending is not None:
            self.record(*self._pending, it.drf[r:r + 1])
        self._pending = (it.x0[r:r + 1], it.action[r:r + 1]) if bool(it.used_mm[r]) else None
        return self.tick(motor_map, it.rf) if bool(it.modes.learn_mm[r]) else None

    def record(self, x0: torch.Tensor, u: torch.Tensor, drf: torch.Tensor) -> None:
        """Store rated motor-map actions: ``x0`` (k, 2, N, N), ``u`` (k, 2), ``drf`` (k,)."""
        self.replay.push(x0, u, drf)

    def due(self, iteration: int) -> bool:
        """A step is due at this phase-2 iteration (every ``every``, enough samples)."""
        return iteration % self.config.every == 0 and len(self.replay) >= self.config.min_samples

    def tick(self, motor_map: Any, rf: torch.Tensor | None = None) -> dict[str, float] | None:
        """Count one phase-2 iteration of the tuned robot and step when due, with its row of
        ``motor_map`` (a ``MotorMap``; ``rf``, the RF of eq. (2), is not used here); returns
        the step's log entry, or None."""
        self.iterations += 1
        if not self.due(self.iterations):
            return None
        r = self.robot
        return self.step(motor_map.w_in[r], motor_map.w_out[r], motor_map.amp[r],
                         iteration=self.iterations)

    def finish(self) -> None:
        """Phase 2 is over: the templates stay where the last step left them."""

    def describe(self) -> dict[str, Any]:
        """The method, for the run's summary."""
        losses = [e["loss"] for e in self.log if e["loss"] == e["loss"]]
        return {"method": "gradient", "parametrisation": self.config.parametrisation,
                "objective": self.config.objective, "grad": self.settle_kwargs.get("grad"),
                "first_loss": losses[0] if losses else None,
                "last_loss": losses[-1] if losses else None}

    # ------------------------------------------------------------------ one step
    def step(self, w_in: torch.Tensor, w_out: torch.Tensor, amp: torch.Tensor,
             iteration: int = -1) -> dict[str, float]:
        """One optimizer step on a replay batch, for the motor map ``w_in`` (U, D), ``w_out``
        (U, 2), ``amp`` (U, 2) of the tuned robot. Returns (and appends to ``log``) what the
        step did."""
        cfg = self.config
        x0, u, drf = self.replay.sample(cfg.batch_size, self.generator)
        net = self.net
        self.optimizer.zero_grad(set_to_none=True)
        with torch.enable_grad():  # also when the loop runs under no_grad
            a, z = self.param.templates()
            res = settle(net, x0.to(net.A.dtype), **self.settle_kwargs)
            stable = res.stable
            noisy = None
            if self.objective.noise > 0:  # the noisy copies, settled with the same templates
                noisy = settle(net, self.objective.noisy(x0, self.generator).to(net.A.dtype),
                               **self.settle_kwargs)
                stable = stable & noisy.stable
            use = stable.nonzero().squeeze(1)
            v = pattern_feature(res, self.feature).index_select(0, use).to(torch.float64)
            v_noisy = None if noisy is None else pattern_feature(
                noisy, self.feature).index_select(0, use).to(torch.float64)
            loss = self.objective(v, u[use], drf[use], w_in.detach(), w_out.detach(),
                                  amp.detach(), x0=x0[use],
                                  v_noisy=v_noisy) if len(use) else None
            if loss is not None:
                # one backward to the RD-CNN's templates and the objective's own parameters
                # (the readout), then the chain rule from the templates to the parametrisation
                obj_params = [p for p in self.objective.parameters() if p.requires_grad]
                g_a, g_z, *g_obj = torch.autograd.grad(loss, [net.A, net.z, *obj_params],
                                                       allow_unused=True)
                pairs = [(t, g) for t, g in ((a, g_a), (z, g_z))
                         if t.requires_grad and g is not None]
                if pairs:
                    torch.autograd.backward([t for t, _ in pairs],
                                            [g.to(t.dtype) for t, g in pairs])
                for p, g in zip(obj_params, g_obj, strict=True):
                    p.grad = g
            penalty = self.param.penalty() * cfg.turing_penalty
            if penalty.requires_grad:
                penalty.backward()
        grad_norm = math.sqrt(sum(float(p.grad.square().sum()) for p in self.param.parameters()
                                  if p.grad is not None))
        before = [p.detach().clone() for p in self.optimizer.param_groups[0]["params"]]
        opt_before = copy.deepcopy(self.optimizer.state_dict())
        self.optimizer.step()
        self._write()
        undone = self._guard(x0)
        if undone:  # back to the templates (and Adam's moments) before the step
            with torch.no_grad():
                for p, old in zip(self.optimizer.param_groups[0]["params"], before,
                                  strict=True):
                    p.copy_(old)
            self.optimizer.load_state_dict(opt_before)
            self._write()
        n = x0.shape[0]
        n_unsettled = int((~res.converged).sum())
        n_unstable = int((res.converged & ~stable).sum())
        entry = {
            "step": self.totals["steps"], "iteration": iteration,
            "loss": float("nan") if loss is None else float(loss.detach()),
            "penalty": float(penalty.detach()),
            "grad_norm": grad_norm, "samples": n, "used": len(use),
            "unsettled": n_unsettled, "unstable": n_unstable,
            "unstable_modes": unstable_modes(net),
            "settle_time": float(res.time.mean()),
            "vocabulary": _vocabulary(res.output[:, 0]),
            "undone": int(undone),
        }
        turing = self.param.turing()
        if turing is not None:
            entry.update(turing)
        self.totals["steps"] += 1
        self.totals["samples"] += n
        self.totals["unsettled"] += n_unsettled
        self.totals["unstable"] += n_unstable
        self.totals["undone"] += int(undone)
        self.log.append(entry)
        return entry

    @torch.no_grad()
    def _guard(self, x0: torch.Tensor) -> bool:
        """Whether the step just taken must be undone: the first ``guard_samples`` of the
        batch, settled with the new templates and with the starting ones, settle a fraction
        below ``min_settled`` times, or take a mean settle time above ``max_settle_growth``
        times, the starting templates' on the same samples (a fixed reference on the same
        inputs: small losses cannot add up step after step, and a batch with more zero
        inputs, which settle at once, does not pass for a faster settle)."""
        cfg = self.config
        k = min(cfg.guard_samples, x0.shape[0])
        if k == 0:
            return False
        xk = x0[:k].to(self.net.A.dtype)
        new = settle(self.net, xk, **self.settle_kwargs)
        ref = settle(self.start_net, xk, **self.settle_kwargs)
        return (float(new.converged.float().mean()) < cfg.min_settled
                * float(ref.converged.float().mean())
                or float(new.time.mean()) > cfg.max_settle_growth * float(ref.time.mean()))

    @torch.no_grad()
    def _write(self) -> None:
        """Copy the parametrisation's templates into the RD-CNN (the next settle uses
        them)."""
        a, z = self.param.templates()
        if not (torch.isfinite(a).all() and torch.isfinite(z).all()):
            raise FloatingPointError("tuning produced non-finite templates: lower tuning.lr")
        self.net.A.copy_(a.to(self.net.A.dtype))
        self.net.z.copy_(z.to(self.net.z.dtype))

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict[str, Any]:
        """Everything needed to continue bit for bit."""
        return {"modules": {k: v.clone() for k, v in self.state_dict().items()
                            if not k.startswith(("net.", "start_net."))},
                # a copy: Adam updates its moment tensors in place
                "optimizer": copy.deepcopy(self.optimizer.state_dict()),
                "rng": self.generator.get_state(),
                "log": [dict(e) for e in self.log], "totals": dict(self.totals),
                "iterations": self.iterations, "pending": self._pending}

    def restore(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`checkpoint` (the RD-CNN's templates are rewritten from it)."""
        self.load_state_dict(state["modules"], strict=False)
        self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
        self.generator.set_state(state["rng"])
        self.log = [dict(e) for e in state["log"]]
        self.totals = dict(state["totals"])
        self.iterations = int(state["iterations"])
        self._pending = state["pending"]
        self._write()


def _vocabulary(pattern: torch.Tensor) -> int:
    """Distinct first-layer patterns (signs of the outputs) in a batch (B, N, N)."""
    return len(torch.unique((pattern.detach() > 0).reshape(pattern.shape[0], -1), dim=0))


def save_templates(net: RDCNN, path: Any, **extra: Any) -> None:
    """Save ``net``'s templates (``A``, ``z``, ``size``, and ``extra``) as a ``templates.pt``
    that :func:`load_templates` (or ``RDCNN(**torch.load(path))`` less the extras) reads."""
    torch.save({"A": net.A.detach().cpu().clone(), "z": net.z.detach().cpu().clone(),
                "size": net.size, **extra}, path)


def load_templates(path: Any) -> RDCNN:
    """An ``RDCNN`` with the templates saved by :func:`save_templates`, in their dtype."""
    data = torch.load(path, map_location="cpu", weights_only=True)
    for key in ("A", "z", "size"):
        if key not in data:
            raise ValueError(f"{path}: not a templates file (no {key!r})")
    net = RDCNN(data["A"], data["z"], size=int(data["size"])).to(data["A"].dtype)
    with torch.no_grad():  # the saved values, not their round trip through the default dtype
        net.A.copy_(data["A"])
        net.z.copy_(data["z"])
    return net
