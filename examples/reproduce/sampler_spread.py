"""Would another sampler widen the base's candidates? Candidate spread of a diffusion base under other samplers.

JITI chooses among the base's own samples, so what it can gain is bounded by how far they differ. The DDIM sampler
of the reproduction's base maps almost every noise to the same chunk (stage 4c's `candidate_spread`: median 0.006
normalized action units). `--policy.candidate_noise_scale` widens the initial noise, which leaves the data's
manifold (the wide candidates are worse on average). A stochastic sampler, DDIM with eta > 0 or DDPM's ancestral
sampling, draws other on-manifold samples of the same learned distribution instead; if the distribution itself is
narrow, it cannot widen them either. This script measures that without simulating: at the states stage 4c recorded
(their critic inputs are the U-Net's global conditioning, `sampling/diffusion.py`), it decodes the base's own chunk
(its own scheduler, noise 0) and N-1 candidates under each sampler, and prints the median and mean
`candidate_spread` per sampler (JSON with `--output`).

    python examples/reproduce/sampler_spread.py examples/reproduce/progress/base60k/base \\
        outputs/reproduce60k/branch_data_mid_r3 --samplers ddim:0,ddim:1,ddim:1:100,ddpm

A sampler is `ddim:ETA[:STEPS]` or `ddpm[:STEPS]`; STEPS defaults to the base's `num_inference_steps` (DDIM) or its
`num_train_timesteps` (DDPM). The initial noise and every step's noise come from one seeded generator per sampler,
so a run repeats exactly.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.critic.branching import candidate_spread


@dataclass(frozen=True)
class Sampler:
    """One way of decoding the base's noise: DDIM (deterministic at eta 0) or DDPM, with its number of steps
    (None: the base's own)."""

    kind: str  # "ddim" or "ddpm"
    eta: float = 0.0
    steps: int | None = None

    @property
    def label(self) -> str:
        steps = "" if self.steps is None else f":{self.steps}"
        return f"ddim:{self.eta:g}{steps}" if self.kind == "ddim" else f"ddpm{steps}"


def parse_sampler(text: str) -> Sampler:
    """`ddim:ETA[:STEPS]` or `ddpm[:STEPS]` (see the module docstring)."""
    parts = text.strip().lower().split(":")
    try:
        if parts[0] == "ddim" and len(parts) in (2, 3):
            eta = float(parts[1])
            if not 0.0 <= eta <= 1.0:
                raise ValueError
            return Sampler("ddim", eta, int(parts[2]) if len(parts) == 3 else None)
        if parts[0] == "ddpm" and len(parts) in (1, 2):
            return Sampler("ddpm", steps=int(parts[1]) if len(parts) == 2 else None)
    except ValueError:
        pass
    raise SystemExit(f"--samplers names '{text}': a sampler is ddim:ETA[:STEPS] (ETA in [0, 1]) or ddpm[:STEPS], "
                     "e.g. ddim:0,ddim:1,ddpm")


def base_sampler(base) -> Sampler:
    """The base's own sampler (what it executes): its scheduler type and inference steps, DDIM at eta 0."""
    return Sampler(base.config.noise_scheduler_type.lower(), 0.0, int(base.diffusion.num_inference_steps))


def sample_chunks(base, global_cond: Tensor, noise: Tensor, sampler: Sampler, generator: torch.Generator) -> Tensor:
    """(B, N, n_action_steps, D) executed rows of the chunks that `sampler` decodes from `noise` (B, N, horizon, D)
    against `global_cond` (B, C), each state's conditioning repeated N times as `sampling/diffusion.py` does.
    DDIM at eta 0 with the base's own steps is exactly LeRobot's `conditional_sample`."""
    from diffusers import DDIMScheduler, DDPMScheduler

    model = base.diffusion
    scheduler_class = DDIMScheduler if sampler.kind == "ddim" else DDPMScheduler
    scheduler = scheduler_class.from_config(model.noise_scheduler.config)
    default_steps = model.num_inference_steps if sampler.kind == "ddim" else base.config.num_train_timesteps
    scheduler.set_timesteps(sampler.steps or default_steps)
    batch, num = noise.shape[:2]
    condition = global_cond.repeat_interleave(num, dim=0)
    sample = noise.flatten(0, 1).clone()
    step_kwargs = {"eta": sampler.eta} if sampler.kind == "ddim" else {}
    with torch.no_grad():
        for t in scheduler.timesteps:
            timestep = torch.full(sample.shape[:1], t, dtype=torch.long)
            output = model.unet(sample, timestep, global_cond=condition)
            sample = scheduler.step(output, t, sample, generator=generator, **step_kwargs).prev_sample
    start = base.config.n_obs_steps - 1
    rows = sample[:, start : start + base.config.n_action_steps]
    return rows.reshape(batch, num, *rows.shape[1:])


def read_states(folders: list[Path], feature_dim: int) -> tuple[Tensor, list[float]]:
    """(S, C) the recorded states' global conditioning from stage 4c's `*.inputs.safetensors` in `folders`, and
    each state's recorded `candidate_spread`."""
    from safetensors.torch import load_file

    features, recorded = [], []
    for folder in folders:
        files = sorted(Path(folder).glob("*.inputs.safetensors"))
        if not files:
            raise SystemExit(f"{folder} holds no *.inputs.safetensors: pass stage 4c's BRANCH_DATA_DIR folders")
        for file in files:
            inputs = load_file(str(file))
            for key in sorted(k for k in inputs if k.endswith("/features")):
                state = inputs[key]
                if state.shape != (feature_dim,):
                    raise SystemExit(
                        f"{file}: {key} has shape {tuple(state.shape)}, but this base's global conditioning has "
                        f"{feature_dim} values: these branches were recorded with another base (or a critic that "
                        "adds inputs, e.g. the elapsed time); pass the base that stage 4c ran")
                features.append(state)
                recorded.append(candidate_spread(inputs[key[: -len("features")] + "candidates"]))
    return torch.stack(features), recorded


def spread_rows(base, features: Tensor, samplers: list[Sampler], num_candidates: int, seed: int) -> list[dict]:
    """Per sampler: the states' candidate spread around the base's own chunk (its sampler from noise 0)."""
    generator = torch.Generator().manual_seed(seed)
    horizon, action_dim = int(base.config.horizon), int(base.config.action_feature.shape[0])
    noise = torch.randn(features.shape[0], num_candidates, horizon, action_dim, generator=generator)
    default = sample_chunks(base, features, noise[:, :1], base_sampler(base), torch.Generator().manual_seed(seed))
    rows = []
    for sampler in samplers:
        candidates = sample_chunks(base, features, noise[:, 1:], sampler, torch.Generator().manual_seed(seed + 1))
        spreads = [candidate_spread(torch.cat([d, c])) for d, c in zip(default, candidates, strict=True)]
        rows.append({"sampler": sampler.label, "states": len(spreads), "median_spread": statistics.median(spreads),
                     "mean_spread": statistics.fmean(spreads),
                     "below_0.001": sum(s < 1e-3 for s in spreads) / len(spreads)})
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(prog="sampler_spread.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("base", type=Path, help="the diffusion base's checkpoint folder (stage 2's pretrained_model, "
                        "or progress/<run>/base)")
    parser.add_argument("folders", nargs="+", type=Path, help="stage 4c output folders (BRANCH_DATA_DIR) whose "
                        "recorded states to decode at")
    parser.add_argument("--samplers", default="ddim:0,ddim:0.5,ddim:1,ddim:1:100,ddpm",
                        help="comma-separated samplers, ddim:ETA[:STEPS] or ddpm[:STEPS] (default: DDIM at eta 0, 0.5 "
                        "and 1 with the base's steps, DDIM eta 1 with 100 steps, DDPM with all training steps)")
    parser.add_argument("--num_candidates", type=int, default=8, help="N, the base's chunk included (default 8, "
                        "JITI's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise generators (default 0)")
    parser.add_argument("--output", type=Path, default=None, help="also write the rows as JSON to this file")
    args = parser.parse_args(argv)
    if args.num_candidates < 2:
        parser.error("--num_candidates must be at least 2: the base's chunk and one candidate to compare it with")
    samplers = [parse_sampler(text) for text in args.samplers.split(",") if text.strip()]
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    from lerobot_jiti.lerobot_compat import diffusion_global_conditioning_dim

    if not (args.base / "config.json").is_file() or json.loads((args.base / "config.json").read_text()).get(
            "type") != "diffusion":
        parser.error(f"{args.base} is not a LeRobot diffusion checkpoint (no config.json of type diffusion): the "
                     "sampler choice applies to a diffusion base only")
    base = DiffusionPolicy.from_pretrained(str(args.base)).eval()
    features, recorded = read_states(args.folders, diffusion_global_conditioning_dim(base))
    rows = spread_rows(base, features, samplers, args.num_candidates, args.seed)
    print(f"{len(recorded)} states; recorded candidates' median spread {statistics.median(recorded):.4f}\n")
    print("| sampler | states | median spread | mean spread | states below 0.001 |\n|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['sampler']} | {row['states']} | {row['median_spread']:.4f} | {row['mean_spread']:.4f} | "
              f"{row['below_0.001']:.2f} |")
    if args.output is not None:
        args.output.write_text(json.dumps({"recorded_median_spread": statistics.median(recorded), "rows": rows},
                                          indent=2) + "\n")


if __name__ == "__main__":
    main()
