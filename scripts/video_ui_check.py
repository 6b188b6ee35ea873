"""Does the installed MLflow UI play our evaluation videos? A headless-browser check (`make video-ui-check`).

It logs a real evaluation-style video (cartpole_swingup, one episode, encoded by shiftnorm.runtime.videos)
to a fresh MLflow store, or uses ``--tracking-uri``/``--run-id`` of an existing run, starts ``mlflow ui``
on it, opens the run's ``videos/step_<frame>.mp4`` artifact in headless Chromium, and asserts that
the page shows a <video> (not an <audio>) element that decodes (width, height and duration known)
and plays (its clock advances). It prints the figures and saves a screenshot.

Needs Chromium and its driver (Debian: ``apt-get install chromium chromium-driver``) and selenium
(``pip install 'selenium<4.40'``); neither is a dependency of the package, so this stays out of CI.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

PLAYS_FOR_S = 1.0  # the video's clock must advance this far


def log_sample_video(uri: str, work: Path) -> tuple[str, str, str]:
    """A real episode's frames as videos/step_0.mp4 of a new run: (experiment id, run id, artifact)."""
    from mlflow.tracking import MlflowClient

    from shiftnorm.data.eval_episodes import run_episodes
    from shiftnorm.envs.dmc import DMCPixels
    from shiftnorm.runtime.tracking import ensure_experiment
    from shiftnorm.runtime.videos import VIDEO_DIR, encode_mp4, video_name

    env = DMCPixels("cartpole_swingup", seed=1, action_repeat=2)
    rng = np.random.default_rng(0)
    done = run_episodes(
        env,
        lambda obs, step, eval_mode: rng.uniform(-1, 1, (1,)).astype(np.float32),
        1,
        0,
        record=lambda ts: env.render_view(256),
    )
    path = encode_mp4(done.video, work / video_name(0), round(env.steps_per_second))
    experiment_id = ensure_experiment(uri, "video-ui-check", (work / "mlruns").as_uri())
    client = MlflowClient(uri)
    run_id = client.create_run(experiment_id).info.run_id
    client.log_artifact(run_id, str(path), artifact_path=VIDEO_DIR)
    client.set_terminated(run_id)
    return experiment_id, run_id, f"{VIDEO_DIR}/{path.name}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_server(url: str, proc: subprocess.Popen, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"mlflow ui exited with {proc.returncode}")
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as response:
                if response.status == 200:
                    return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"mlflow ui did not answer at {url} within {timeout_s} s")


PROBE_JS = """
const v = document.querySelector('video');
const a = document.querySelector('audio');
if (!v) { return {video: false, audio: !!a}; }
v.muted = true;
v.play().catch(() => {});
return {video: true, audio: !!a, src: v.currentSrc || v.src, width: v.videoWidth, height: v.videoHeight,
        duration: v.duration, time: v.currentTime, ready: v.readyState,
        error: v.error ? v.error.code : null};
"""


def probe(url: str, screenshot: Path, timeout_s: float = 90) -> dict:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    flags = ("--headless=new", "--no-sandbox", "--disable-gpu", "--autoplay-policy=no-user-gesture-required")
    for flag in flags:
        options.add_argument(flag)
    options.binary_location = "/usr/bin/chromium"
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    try:
        driver.set_window_size(1400, 900)
        driver.get(url)
        deadline, state = time.monotonic() + timeout_s, {}
        while time.monotonic() < deadline:
            state = driver.execute_script(PROBE_JS)
            if state.get("error") or (state.get("video") and state.get("time", 0) >= PLAYS_FOR_S):
                break
            time.sleep(0.5)
        driver.save_screenshot(str(screenshot))
        return state
    finally:
        driver.quit()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracking-uri", help="an existing store (default: a new one with a sample video)")
    parser.add_argument("--run-id", help="with --tracking-uri: the run whose video to open")
    parser.add_argument("--experiment-id", help="with --run-id")
    parser.add_argument("--artifact", default="videos/step_0.mp4")
    parser.add_argument("--screenshot", type=Path, default=Path("video-ui-check.png"))
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="video-ui-check-"))
    if args.tracking_uri:
        uri, experiment_id, run_id = args.tracking_uri, args.experiment_id, args.run_id
        artifact = args.artifact
    else:
        uri = f"sqlite:///{work}/mlflow.db"
        experiment_id, run_id, artifact = log_sample_video(uri, work)
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri, "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        base = f"http://127.0.0.1:{port}"
        wait_for_server(base, server)
        url = f"{base}/#/experiments/{experiment_id}/runs/{run_id}/artifacts/{artifact}"
        state = probe(url, args.screenshot)
    finally:
        server.terminate()
        server.wait(timeout=30)
    import mlflow

    print(f"MLflow {mlflow.__version__}, {url}")
    print(f"page state: {state}; screenshot {args.screenshot}")
    plays = state.get("video") and not state.get("audio") and state.get("width", 0) > 0
    plays = plays and state.get("time", 0) >= PLAYS_FOR_S and not state.get("error")
    print("PLAYS: a <video> that decodes and advances" if plays else "DOES NOT PLAY")
    sys.exit(0 if plays else 1)


if __name__ == "__main__":
    main()
