"""``perf.cpu_mode``: which execution mode a CPU run takes, from the CPU's flags, and what it records."""

from __future__ import annotations

import pytest

from shiftnorm.bench.modes import cpu_mode_summary, mode_overrides
from shiftnorm.runtime.cpu_mode import apply_cpu_mode, choose_cpu_execution

from .conftest import compose_config

# /proc/cpuinfo flag sets (the ones CPU_FLAGS keeps) of the three CPUs docs/benchmarks.md measured
SAPPHIRE_RAPIDS = ["amx_bf16", "avx512_bf16", "avx512f", "avx2"]
EPYC_AVX512_BF16 = ["avx512_bf16", "avx512f", "avx2"]
EPYC_AVX2 = ["avx2"]


@pytest.mark.parametrize(
    ("flags", "precision", "channels_last", "compile_", "mode"),
    [
        (SAPPHIRE_RAPIDS, "bf16-mixed", True, True, "bf16+channels_last+compile"),
        (EPYC_AVX512_BF16, "bf16-mixed", True, True, "bf16+channels_last+compile"),
        (EPYC_AVX2, "32-true", False, False, "fp32"),
        (["avx512f", "avx2"], "32-true", False, False, "fp32"),  # AVX-512 without its bf16 instructions
        ([], "32-true", False, False, "fp32"),  # no /proc/cpuinfo (macOS): nothing assumed
    ],
)
def test_auto_follows_the_cpu_s_native_bf16(flags, precision, channels_last, compile_, mode) -> None:
    cfg = compose_config(["perf.cpu_mode=auto", "trainer.precision=16-mixed", "perf.compile=true"])
    line = apply_cpu_mode(cfg, "cpu", flags)
    assert (cfg.trainer.precision, cfg.perf.channels_last, cfg.perf.compile) == (
        precision,
        channels_last,
        compile_,
    )
    assert line.startswith(f"perf.cpu_mode=auto: {mode} (")
    # the bench's mode name gives back the same keys (its update section times that mode)
    chosen = choose_cpu_execution(flags)
    by_bench = compose_config(mode_overrides(chosen.mode))
    assert (by_bench.trainer.precision, by_bench.perf.channels_last, by_bench.perf.compile) == (
        precision,
        channels_last,
        compile_,
    )


def test_manual_and_a_gpu_run_keep_the_keys_as_set() -> None:
    overrides = ["trainer.precision=bf16-mixed", "perf.channels_last=true"]
    manual = compose_config(overrides)
    assert manual.perf.cpu_mode == "manual"  # the default: a run's mode is what its config says
    assert apply_cpu_mode(manual, "cpu", EPYC_AVX2) is None
    assert (manual.trainer.precision, manual.perf.channels_last) == ("bf16-mixed", True)
    on_gpu = compose_config(["perf.cpu_mode=auto", *overrides])
    assert "training on cuda, not a CPU" in apply_cpu_mode(on_gpu, "cuda", EPYC_AVX2)
    assert (on_gpu.trainer.precision, on_gpu.perf.channels_last) == ("bf16-mixed", True)


def test_resolving_twice_gives_the_same_keys() -> None:
    """run() resolves before comparing a checkpoint's config, train() again: the same result."""
    cfg = compose_config(["perf.cpu_mode=auto"])
    apply_cpu_mode(cfg, "cpu", EPYC_AVX512_BF16)
    first = (cfg.trainer.precision, cfg.perf.channels_last, cfg.perf.compile)
    apply_cpu_mode(cfg, "cpu", EPYC_AVX512_BF16)
    assert (cfg.trainer.precision, cfg.perf.channels_last, cfg.perf.compile) == first


def test_a_bad_cpu_mode_is_refused_naming_the_allowed_ones() -> None:
    from shiftnorm.config.validate import ConfigError, validate

    with pytest.raises(ConfigError) as exc:
        validate(compose_config(["perf.cpu_mode=fast"]), on_this_machine=False)
    assert exc.value.errors == ["perf.cpu_mode='fast': allowed manual, auto"]


def test_the_bench_reports_the_chosen_mode_s_time_over_fp32() -> None:
    rows = [
        {"agent": "drqv2", "mode": "fp32", "status": "ok", "seconds_per_update": 0.40},
        {"agent": "drqv2", "mode": "bf16+channels_last+compile", "status": "ok", "seconds_per_update": 0.25},
        {"agent": "shiftnorm", "mode": "fp32", "status": "ok", "seconds_per_update": 1.00},
        {
            "agent": "shiftnorm",
            "mode": "bf16+channels_last+compile",
            "status": "timeout",
            "seconds_per_update": None,
        },
    ]
    summary = cpu_mode_summary({"rows": rows}, EPYC_AVX512_BF16)
    assert summary["mode"] == "bf16+channels_last+compile"
    assert summary["x_fp32"] == {"drqv2": 0.625}  # shiftnorm's chosen mode did not finish: no ratio
    assert cpu_mode_summary(None, EPYC_AVX2)["x_fp32"] == {}


@pytest.mark.system
def test_a_run_records_the_mode_auto_took(tmp_path, monkeypatch, caplog) -> None:
    """A real tiny run on a CPU said to lack native bf16: the bf16 it was given becomes fp32, and MLflow's
    params and the checkpoint's config record the mode that ran, next to perf.cpu_mode=auto."""
    import torch

    from shiftnorm.runtime import cpu_mode

    from .conftest import SMALL_PIXELS, tiny_run

    monkeypatch.setattr(cpu_mode, "this_cpu_flags", lambda: EPYC_AVX2)
    overrides = [*SMALL_PIXELS, "perf.cpu_mode=auto", "trainer.precision=bf16-mixed", "eval_every_frames=0"]
    with caplog.at_level("INFO", logger="shiftnorm"):
        _, outcome, client = tiny_run(tmp_path, [*overrides, "task.num_train_frames=600"])
    assert outcome.status == "FINISHED"
    params = client.get_run(outcome.run_id).data.params
    assert (params["perf.cpu_mode"], params["trainer.precision"], params["perf.compile"]) == (
        "auto",
        "32-true",
        "False",
    )
    assert "perf.cpu_mode=auto: fp32 (no amx_bf16, no avx512_bf16" in caplog.text
    final = next(tmp_path.rglob("final.ckpt"))  # its copy in the artifact store is the same file
    saved = torch.load(final, map_location="cpu", weights_only=False)
    (config,) = [v["config"] for k, v in saved["callbacks"].items() if k.startswith("FrameCheckpointer")]
    assert config["trainer.precision"] == "32-true" and config["perf.cpu_mode"] == "auto"
