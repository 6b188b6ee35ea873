"""The console report: a heading and one table per section, the same figures the JSON holds."""

from __future__ import annotations

from typing import Any

from shiftnorm.bench.table import print_table


def print_machine(result: dict[str, Any]) -> None:
    m = result["machine"]
    print(f"{result['date']}  {m['cpu']}, {m['cpu_cores']} cores, torch {m['torch']}, device {m['device']}")
    print(
        f"load average before {result['load_before']}, after {result['load_after']}; torch threads "
        f"{m['torch_threads']}, OMP_WAIT_POLICY={m['OMP_WAIT_POLICY']}, MUJOCO_GL={m['MUJOCO_GL']}, "
        f"malloc {m.get('malloc')}"
    )


def print_env(env: dict[str, Any]) -> None:
    print(
        f"\nenv {env['task']}: physics only {env['physics_frames_per_s']:.0f} frames/s; "
        f"renderer {env['renderer']}"
    )
    print_table(
        ["render setting", "render ms", "x full", "env frames/s", "x full", "pixel diff"],
        [
            [
                r["setting"],
                r["render_ms"],
                r["render_ms_ratio"],
                r["env_frames_per_s"],
                r["ratio"],
                r["mean_abs_pixel_diff_vs_full"],
            ]
            for r in env["rows"]
        ],
        ["", ".2f", ".2f", ".1f", ".2f", ".2f"],
    )


def print_replay(rep: dict[str, Any]) -> None:
    print(f"\nreplay (batch {rep['batch_size']}, capacity {rep['capacity']}, batches to {rep['to_device']})")
    ok = [r for r in rep["rows"] if r["status"] == "ok"]
    print_table(
        ["frames on", "add us", "x host", "sample ms", "x host", "bytes/transition"],
        [
            [
                r["frames_on"],
                r["add_us"],
                r["add_ratio"],
                r["sample_ms"],
                r["sample_ratio"],
                r["bytes_per_transition"],
            ]
            for r in ok
        ],
        ["", ".1f", ".2f", ".2f", ".2f", "d"],
        [([r["frames_on"]], r["status"]) for r in rep["rows"] if r["status"] != "ok"],
    )


def print_updates(up: dict[str, Any]) -> None:
    first = up.get("first_agent", "")
    print(
        f"\nseconds per update at batch {up['batch_size']} (median of {up['updates']}, every agent and mode"
        f" interleaved; ratios to fp32 eager and to {first} in the same mode)"
    )
    print_table(
        ["agent", "mode", "s/update", "x fp32", f"x {first}", "warm-up s"],
        [
            [
                r["agent"],
                r["mode"],
                r["seconds_per_update"],
                r["ratio"],
                r.get("ratio_to_first_agent"),
                r["warmup_s"],
            ]
            for r in up["rows"]
            if r["status"] == "ok"
        ],
        ["", "", ".4f", ".2f", ".2f", ".1f"],
        [([r["agent"], r["mode"]], r["status"]) for r in up["rows"] if r["status"] != "ok"],
    )


def print_cpu_mode(cm: dict[str, Any]) -> None:
    measured = ", ".join(f"{agent} {x:.2f}x" for agent, x in cm["x_fp32"].items())
    gain = (
        f"measured here: {measured} of fp32 eager's time per update"
        if measured
        else f"its gain is not measured here (add --modes fp32,{cm['mode']})"
    )
    print(f"\nperf.cpu_mode=auto on this CPU takes {cm['mode']} ({cm['why']}); {gain}")


def print_e2e(e2e: dict[str, Any]) -> None:
    print(f"\nend to end, {e2e['task']}, batch {e2e['batch_size']}, {e2e['updates']} updates, no evaluation")
    print_table(
        ["agent", "mode", "batch", "frames/s", "x fp32"],
        [
            [r["agent"], r["mode"], r["batch_size"], r["frames_per_s"], r["ratio"]]
            for r in e2e["rows"]
            if r["status"] == "ok"
        ],
        ["", "", "d", ".2f", ".2f"],
        [([r["agent"], r["mode"]], r["status"]) for r in e2e["rows"] if r["status"] != "ok"],
    )


def print_threads(th: dict[str, Any]) -> None:
    print(
        f"\nOMP_WAIT_POLICY, {th['agent']} fp32 at batch {th['batch_size']}: alone (quiet) and two identical "
        f"processes at once (loaded); ratios to {th['baseline']}"
    )
    ok = [r for r in th["rows"] if r["status"] == "ok"]
    print_table(
        ["policy", "load", "s/update", "x", "e2e frames/s", "x"],
        [
            [
                r["policy"],
                r["load"],
                r["seconds_per_update"],
                r.get("seconds_per_update_ratio"),
                r["e2e_frames_per_s"],
                r.get("e2e_frames_per_s_ratio"),
            ]
            for r in ok
        ],
        ["", "", ".3f", ".2f", ".1f", ".2f"],
        [([r["policy"], r["load"]], r["status"]) for r in th["rows"] if r["status"] != "ok"],
    )


def print_concurrent_eval(ce: dict[str, Any]) -> None:
    print(
        f"\nEVALUATION IN THE LOOP OR ON ITS OWN THREAD: {ce['agent']} on {ce['task']}, fp32, "
        f"{ce['updates']} updates, evaluations of {ce['episodes_per_eval']} episodes at the start, "
        f"middle and end; frames/s over the whole fit; same eval returns: {ce['same_returns']}"
    )
    print_table(
        ["case", "frames", "seconds", "frames/s", "x"],
        [[r["case"], r["frames"], r["seconds"], r["frames_per_s"], r["ratio"]] for r in ce["rows"]],
        ["", "", ".1f", ".1f", ".2f"],
    )


def print_report(result: dict[str, Any]) -> None:
    """The machine and load, then every measured section of ``result``."""
    print_machine(result)
    if "env" in result:
        print_env(result["env"])
    if "replay" in result:
        print_replay(result["replay"])
    if "updates" in result:
        print_updates(result["updates"])
    if "cpu_mode" in result:
        print_cpu_mode(result["cpu_mode"])
    if "e2e" in result:
        print_e2e(result["e2e"])
    if "threads" in result:
        print_threads(result["threads"])
    if "concurrent_eval" in result:
        print_concurrent_eval(result["concurrent_eval"])


def print_projection(proj: dict[str, Any]) -> None:
    """The projected hours, headed as a projection so that nobody reads them as measured."""
    print(
        f"\nPROJECTION (not measured): the paper grid, {proj['frames_per_agent'] / 1e6:.0f}M frames "
        f"per agent ({proj['seeds']} seeds x {len(proj['tasks'])} tasks), one run at a time on this "
        f"machine; evaluation adds {proj['eval_frames_per_train_frame']:.2f} rendered frames per "
        "training frame"
    )
    print_table(
        ["agent", "mode", "train h", "eval h", "total h"],
        [[r["agent"], r["mode"], r["train_hours"], r["eval_hours"], r["total_hours"]] for r in proj["rows"]],
        ["", "", ".0f", ".0f", ".0f"],
    )
    if proj["agents_not_measured"]:
        print(
            f"not measured end to end: {', '.join(proj['agents_not_measured'])} (add them with --e2e-agents)"
        )
