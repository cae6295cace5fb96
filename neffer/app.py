"""The Hydra entry point: ``python -m neffer.app`` (``make run``).

Until the paper's experiment lands this runs the perception demo: it settles a batch of
sensor-like inputs (``neffer.sensing.sensor_like`` through the afferent map of Fig. 2b) on the
RD-CNN of §2.2, prints the pattern vocabulary and the settle statistics, and writes
``patterns.png`` (a gallery of the most frequent first-layer patterns) and ``summary.json``
into the run directory. Any config value can be overridden on the command line
(``python -m neffer.app perception.d2=4 demo.n_inputs=500``) or swept with ``--multirun``.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from neffer.perception import RDCNN, turing_analysis
from neffer.sensing import Scaling, afferent_map, sensor_like

_TURING_KEYS = ("mu", "eps", "s", "d1", "d2")
_PERCEPTION_KEYS = set(_TURING_KEYS) | {"size", "settle"}
_SETTLE_KEYS = {"t_max", "dt_safety", "method", "on_unsettled", "check_every", "dt", "rtol",
                "atol", "check_interval", "grad", "grad_tol"}


def build_rdcnn(cfg: DictConfig | dict) -> RDCNN:
    """The RD-CNN of the ``perception`` config group (hand-set Turing templates)."""
    cfg = _plain(cfg)
    unknown = set(cfg) - _PERCEPTION_KEYS
    if unknown:
        raise ValueError(f"perception: unknown key(s) {sorted(unknown)}; allowed: "
                         f"{sorted(_PERCEPTION_KEYS)}")
    missing = [k for k in _TURING_KEYS if k not in cfg]
    if missing:
        raise ValueError(f"perception: missing key(s) {missing}")
    return RDCNN.from_turing(*(cfg[k] for k in _TURING_KEYS), size=cfg.get("size", 5))


def settle_kwargs(cfg: DictConfig | dict) -> dict[str, Any]:
    """Keyword arguments of ``RDCNN.settle`` from ``perception.settle``."""
    kwargs = _plain(cfg).get("settle", {}) or {}
    unknown = set(kwargs) - _SETTLE_KEYS
    if unknown:
        raise ValueError(f"perception.settle: unknown key(s) {sorted(unknown)}; allowed: "
                         f"{sorted(_SETTLE_KEYS)}")
    return kwargs


def run_demo(cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """Settle ``demo.n_inputs`` sensor-like inputs; write ``patterns.png`` and
    ``summary.json`` into ``out_dir`` and return the summary. Interrupting it (Ctrl-C) keeps
    what was settled so far and says so in the summary."""
    from neffer._render import pattern_gallery

    demo = cfg.demo
    for key in ("n_inputs", "chunk", "gallery", "top"):
        value = demo[key]
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"demo.{key} must be an int >= 1, got {value!r}")
    net = build_rdcnn(cfg.perception)
    kwargs = settle_kwargs(cfg.perception)
    p = cfg.perception
    report = turing_analysis(p.mu, p.eps, p.s, p.d1, p.d2, size=net.size)
    gen = torch.Generator().manual_seed(int(cfg.seed))
    cs = sensor_like(demo.n_inputs, gen, p_none=cfg.sensing.p_none,
                     scaling=Scaling(**cfg.world.scaling),
                     obstacle_range=cfg.sensing.obstacle_range,
                     target_range=cfg.sensing.target_range)
    x0 = afferent_map(cs, size=net.size)

    patterns, times, converged = [], [], []
    interrupted = False
    t0 = time.perf_counter()
    with torch.no_grad(), tqdm(total=demo.n_inputs, desc="settling", unit="pattern") as bar:
        try:
            for start in range(0, demo.n_inputs, demo.chunk):
                res = net.settle(x0[start:start + demo.chunk], **kwargs)
                patterns.append(res.pattern)
                times.append(res.time)
                converged.append(res.converged)
                bar.update(len(res.time))
        except KeyboardInterrupt:
            interrupted = True
    elapsed = time.perf_counter() - t0
    if not patterns:
        raise KeyboardInterrupt("interrupted before the first chunk settled")
    pattern, time_, conv = torch.cat(patterns), torch.cat(times), torch.cat(converged)
    n = len(conv)
    keys = [tuple(int(v) for v in row) for row in pattern.sign().reshape(n, -1).tolist()]
    counts = Counter(keys)
    top = counts.most_common(max(demo.gallery, demo.top))
    out_dir.mkdir(parents=True, exist_ok=True)
    gallery = pattern_gallery(out_dir / "patterns.png",
                              [torch.tensor(k).view(net.size, net.size) for k, _ in
                               top[:demo.gallery]],
                              [c for _, c in top[:demo.gallery]], n)
    summary = {
        "inputs": n,
        "interrupted": interrupted,
        "settled_fraction": float(conv.float().mean()),
        "distinct_patterns": len(counts),
        "settle_time_mean": float(time_.mean()),
        "settle_time_max": float(time_.max()),
        "ms_per_pattern": elapsed / n * 1e3,
        "turing_conditions_ok": report.ok,
        "unstable_modes": [[m, k] for m, k, _, _ in report.unstable_modes],
        "top_patterns": [{"pattern": list(k), "count": c} for k, c in top[:demo.top]],
        "templates": OmegaConf.to_container(cfg.perception, resolve=True),
        "gallery": str(gallery),
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    _print_summary(summary, top[:demo.top], net.size, out_dir)
    return summary


def _print_summary(s: dict[str, Any], top, size: int, out_dir: Path) -> None:
    print(f"\nRD-CNN perception demo: {s['inputs']} sensor-like inputs"
          + (" (interrupted)" if s["interrupted"] else ""))
    print(f"  Turing conditions: {'ok' if s['turing_conditions_ok'] else 'FAIL'}, "
          f"{len(s['unstable_modes'])} unstable grid modes")
    print(f"  settled: {s['settled_fraction']:.2%}   distinct first-layer patterns: "
          f"{s['distinct_patterns']}")
    print(f"  settle time: mean {s['settle_time_mean']:.2f}, max {s['settle_time_max']:.2f} "
          f"(CNN time units); {s['ms_per_pattern']:.3f} ms per pattern")
    print("  most frequent patterns (+ = y 1, - = y -1, . = linear):")
    for k, c in top:
        rows = ["".join("+" if v > 0 else "-" if v < 0 else "." for v in k[r * size:(r + 1) * size])
                for r in range(size)]
        print(f"    {c / s['inputs']:6.2%}  " + " ".join(rows))
    print(f"  wrote {out_dir / 'patterns.png'} and {out_dir / 'summary.json'}")


def _plain(cfg: Any) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return dict(cfg)


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> dict[str, Any]:
    """Hydra entry point: the run directory comes from ``hydra.run.dir``."""
    out_dir = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
    return run_demo(cfg, out_dir)


if __name__ == "__main__":
    main()
