"""Record each built-in arm scenario and screenshot it in Rerun's web viewer, as a user sees it.

For every arm scenario (``avic list``; or those named with ``--scenarios``): ``avic run NAME
--rerun save=OUT/NAME.rrd`` (the duration capped by ``--max-duration``), then the recording is
served by the viewer shipped with rerun-sdk (``rerun --serve-web``) on free local ports and
opened in headless Chromium by the shared screenshot tool's ``shoot.py``
(``../shared/tools/rerun-screenshot``: software WebGL, Playwright with Debian's chromium),
which writes ``OUT/NAME.png``. PNGs are palette-quantised to stay small (< 300 kB at
1280x720). ``--serve`` also checks ``avic run arm-plane --rerun serve=PORT``: it opens the
printed URL and screenshots it (``OUT/serve.png``) while the run's server is up.

Look at every PNG (the software rasteriser of a loaded machine needs ``--wait`` seconds,
90 by default, to ingest and draw a recording (a shorter wait shows it half loaded)).

usage: python scripts/rerun_screenshots.py [--out DIR] [--scenarios a,b] [--max-duration S]
       [--size WxH] [--wait S] [--tool DIR] [--serve]
needs, once: apt-get update && apt-get install -y chromium; the tool's Playwright venv
(``$HOME/.cache/rrd-screenshot-venv``, made by running ``rrd-screenshot`` once, or here).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The shared tool, beside the clone (``../shared/tools/rerun-screenshot``) or one level up
#: from a worktree; ``RRD_SCREENSHOT_TOOL`` overrides.
_CANDIDATES = [ROOT.parent / "shared", ROOT.parent.parent / "shared"]
DEFAULT_TOOL = Path(os.environ.get("RRD_SCREENSHOT_TOOL", "")) if os.environ.get(
    "RRD_SCREENSHOT_TOOL"
) else next((c / "tools" / "rerun-screenshot" for c in _CANDIDATES
             if (c / "tools" / "rerun-screenshot").is_dir()), _CANDIDATES[0])  # fmt: skip
VENV = Path(os.environ.get("RRD_SHOT_VENV", Path.home() / ".cache" / "rrd-screenshot-venv"))
MAX_PNG = 300_000  # bytes


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(url: str, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            time.sleep(0.3)
    raise SystemExit(f"no answer from {url} within {timeout:g} s")


def playwright_python() -> Path:
    py = VENV / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        subprocess.run([str(VENV / "bin" / "pip"), "install", "-q", "playwright"], check=True)
    return py


def shoot(tool: Path, url: str, png: Path, size: str, wait: float) -> None:
    """Open ``url`` in headless Chromium with the tool's shoot.py, wait, screenshot."""
    prefix = png.with_suffix("")
    actions = [["waitlog", "event handlers installed", 180], ["wait", wait], ["shot", "x"]]
    log = png.with_suffix(".console.log")
    with open(log, "w") as f:
        subprocess.run([str(playwright_python()), str(tool / "shoot.py"), url, str(prefix),
                        "--size", size, "--waits", "1", "--actions", json.dumps(actions)],
                       stdout=f, stderr=subprocess.STDOUT, check=False)  # fmt: skip
    shot = Path(f"{prefix}-x.png")
    Path(f"{prefix}-001s.png").unlink(missing_ok=True)
    if not shot.exists():
        raise SystemExit(f"no screenshot of {url}; see {log}")
    shot.replace(png)
    shrink(png)


def shrink(png: Path) -> None:
    """Palette-quantise a PNG above MAX_PNG bytes (the viewer's flat colours survive)."""
    if png.stat().st_size <= MAX_PNG:
        return
    from PIL import Image

    with Image.open(png) as im:
        im.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(
            png, optimize=True
        )


def viewer_binary() -> str:
    from avic.recorder.modes import viewer_executable

    exe = viewer_executable()
    if exe is None:
        raise SystemExit("no rerun viewer binary (install rerun-sdk)")
    return exe


def avic(*args: str, **kw: object) -> subprocess.Popen[str]:
    code = "import sys; from avic.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen([sys.executable, "-c", code, *args], text=True, **kw)  # type: ignore[call-overload]


def record_and_shoot(name: str, duration: float, out: Path, tool: Path, size: str,
                     wait: float) -> Path:  # fmt: skip
    rrd = out / f"{name}.rrd"
    p = avic("run", name, "--set", f"duration={duration:g}", "--rerun", f"save={rrd}",
             "--out", str(out / "runs" / name), "--no-plots", stdout=subprocess.DEVNULL)  # fmt: skip
    if p.wait() != 0 or not rrd.exists():
        raise SystemExit(f"avic run {name} failed")
    grpc, http = free_port(), free_port()
    env = {**os.environ, "RUST_LOG": "off"}
    server = subprocess.Popen([viewer_binary(), "--serve-web", "--bind", "127.0.0.1",
                               "--port", str(grpc), "--web-viewer-port", str(http), str(rrd)],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        wait_http(f"http://127.0.0.1:{http}/")
        url = f"http://127.0.0.1:{http}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        png = out / f"{name}.png"
        shoot(tool, url, png, size, wait)
        return png
    finally:
        server.terminate()
        server.wait(timeout=30)


def serve_check(out: Path, tool: Path, size: str, wait: float) -> Path:
    """``avic run arm-plane --rerun serve=PORT``: open the printed URL, screenshot it."""
    port = free_port()
    p = avic("run", "arm-plane", "--set", "duration=3", "--rerun", f"serve={port}",
             "--out", str(out / "runs" / "serve"), "--no-plots", stdout=subprocess.PIPE)  # fmt: skip
    try:
        url = ""
        assert p.stdout is not None
        for line in p.stdout:
            print(line, end="")
            if line.startswith("rerun: open "):
                url = line.split()[2]
            if line.startswith("rerun: serving"):
                break
        if not url:
            raise SystemExit("avic run --rerun serve printed no URL")
        png = out / "serve.png"
        shoot(tool, url, png, size, wait)
        return png
    finally:
        p.send_signal(signal.SIGINT)
        print("serve exit status after Ctrl-C:", p.wait(timeout=60))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/rerun-screenshots", help="output folder")
    ap.add_argument(
        "--scenarios", default="", help="comma-separated names (default: every arm built-in)"
    )
    ap.add_argument(
        "--max-duration", type=float, default=8.0, help="cap on each run's duration [s]"
    )
    ap.add_argument("--size", default="1280x720", help="browser viewport WxH")
    ap.add_argument("--wait", type=float, default=90.0, help="seconds to let the viewer load")
    ap.add_argument("--tool", default=str(DEFAULT_TOOL), help="the rerun-screenshot tool's folder")
    ap.add_argument("--serve", action="store_true", help="also screenshot --rerun serve")
    args = ap.parse_args()
    if shutil.which("chromium") is None:
        raise SystemExit("chromium missing: apt-get update && apt-get install -y chromium")
    tool = Path(args.tool)
    if not (tool / "shoot.py").exists():
        raise SystemExit(f"--tool {tool}: no shoot.py there")
    from avic.scenario import all_scenarios

    scns = {n: s for n, s in all_scenarios().items() if s.level == "arm"}
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()] or list(scns)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        d = (
            min(float(scns[name].duration), args.max_duration)
            if name in scns
            else args.max_duration
        )
        png = record_and_shoot(name, d, out, tool, args.size, args.wait)
        print(f"{name}: {png} ({png.stat().st_size / 1e3:.0f} kB)")
    if args.serve:
        png = serve_check(out, tool, args.size, args.wait)
        print(f"serve: {png} ({png.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
