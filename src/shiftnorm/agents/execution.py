"""Execution modes that run the same algorithm faster: channels-last memory format and torch.compile.

bf16 autocast is Lightning's ``trainer.precision=bf16-mixed``; it covers ``training_step`` only, so
acting stays fp32. Nothing here changes what is computed, only how: the default (both off) leaves
the agent exactly as constructed, fp32 eager, the reference numbers.

- channels_last: every 4-d parameter (the conv weights) and every image batch entering an encoder
  in NHWC memory format. Values, shapes and the flattened feature order are unchanged; only the
  kernels oneDNN / cuDNN pick differ, so results agree with fp32 NCHW to float rounding.
- compile: ``nn.Module.compile`` in place on each encoder and each MLP / trunk (the Sequentials
  outside the encoders), so state_dict keys, checkpoints and target-network copies are unchanged.
  Exploration noise and the augmentation stay eager, so every RNG stream is consumed as in eager
  mode. ``compile_mode="reduce-overhead"`` also captures CUDA graphs on a GPU (inductor skips them on
  CPU); the agent then marks each update as a new CUDA-graph step.
"""

from __future__ import annotations

import torch
from torch import nn

from shiftnorm.nets.encoder import BatchNormConvEncoder, ConvEncoder

COMPILE_MODES = ("default", "reduce-overhead", "max-autotune", "max-autotune-no-cudagraphs")
ENCODERS = (ConvEncoder, BatchNormConvEncoder)


def compile_targets(agent: nn.Module) -> list[nn.Module]:
    """The encoders and the Sequentials outside them: every network an update calls directly.

    Actor and Critic are not compiled themselves: updates call ``critic.trunk`` and
    ``critic.heads`` directly, which would bypass a compiled ``Critic.forward``.
    """
    targets: list[nn.Module] = []
    inside_encoder: set[int] = set()
    for module in agent.modules():
        if id(module) in inside_encoder:
            continue
        if isinstance(module, ENCODERS):
            targets.append(module)
            inside_encoder.update(id(m) for m in module.modules())
        elif isinstance(module, nn.Sequential):
            targets.append(module)
            inside_encoder.update(id(m) for m in module.modules())  # no nested Sequentials twice
    return targets


def apply_execution(
    agent: nn.Module, channels_last: bool = False, compile: bool = False, compile_mode: str = "default"
) -> nn.Module:
    """Switch ``agent`` (in place) to the given execution modes; returns it."""
    if compile_mode not in COMPILE_MODES:
        raise ValueError(f"compile_mode={compile_mode!r}: allowed {', '.join(COMPILE_MODES)}")
    if channels_last:
        agent.to(memory_format=torch.channels_last)
        for module in agent.modules():
            if isinstance(module, ENCODERS):
                module.channels_last = True
    if compile:
        for module in compile_targets(agent):
            # static shapes: the few batch sizes (1 to act, B and K*B to update) each get a graph
            module.compile(mode=compile_mode, dynamic=False)
            if isinstance(module, ENCODERS):
                module.compiled = True
    agent.cuda_graph_steps = compile and compile_mode == "reduce-overhead"
    return agent


def mark_cuda_graph_step(agent: nn.Module) -> None:
    """Tell CUDA-graph trees that a new update begins (outputs of the last one may be reused)."""
    if getattr(agent, "cuda_graph_steps", False) and torch.cuda.is_available():
        torch.compiler.cudagraph_mark_step_begin()
