"""Running the sub-benchmarks: one process each (never in parallel), its JSON and plot
collected, failures recorded instead of raised; the machine description."""

from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "bench"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class Part:
    name: str
    section: int
    title: str
    script: str



def ros_domain(env: dict):
    """Localhost discovery and a free domain id for the whole run (rmw_test_fixture's isolation),
    else the inherited one, else one from the process id; never the default 0."""
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    inherited = os.environ.get("ROS_DOMAIN_ID", "")
    release = None
    try:
        from rmw_test_fixture_implementation import rmw_test_isolation_start, rmw_test_isolation_stop

        os.environ.pop("ROS_DOMAIN_ID", None)
        rmw_test_isolation_start()
        release = rmw_test_isolation_stop
    except Exception:
        pass
    domain = os.environ.get("ROS_DOMAIN_ID", "")
    if domain in ("", "0"):
        domain = inherited if inherited not in ("", "0") else str(10 + os.getpid() % 90)
    os.environ["ROS_DOMAIN_ID"] = domain
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = domain
    return domain, release


def has_option(script: Path, option: str) -> bool:
    try:
        return f'"{option}"' in script.read_text() or f"'{option}'" in script.read_text()
    except OSError:
        return False


def run_part(part: Part, quick: bool, tmp: Path, env: dict, timeout: float, log=print) -> dict:
    """Run one sub-benchmark as a process; never raises."""
    script = BENCH / part.script
    js, png = tmp / f"{part.name}.json", tmp / f"{part.name}.png"
    res = {"status": "failed", "script": f"bench/{part.script}", "rc": None, "wall_s": None, "error": None}
    if not script.is_file():
        res["error"] = f"bench/{part.script} does not exist"
        return res
    cmd = [sys.executable, str(script), "--json", str(js)]
    if has_option(script, "--plot"):
        cmd += ["--plot", str(png)]
    if quick:
        cmd.append("--quick")
    res["command"] = " ".join(["python", f"bench/{part.script}"] + [
        a if not a.startswith(str(tmp)) else Path(a).name for a in cmd[2:]])
    out_path, err_path = tmp / f"{part.name}.stdout", tmp / f"{part.name}.stderr"
    log(f"[run_all] {part.name}: {res['command']}", flush=True)
    t0 = time.perf_counter()
    with open(out_path, "wb") as out, open(err_path, "wb") as err:
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            res["error"] = f"timed out after {timeout:g} s"
        finally:
            if proc.poll() is None:   # SIGINT first (bench_ros stops its nodes), then SIGKILL
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                    proc.wait(15)
                except (subprocess.TimeoutExpired, ProcessLookupError):
                    pass
                if proc.poll() is None:
                    try:
                        os.killpg(proc.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    proc.wait(10)
    res["wall_s"] = time.perf_counter() - t0
    res["rc"] = proc.returncode
    stdout = out_path.read_text(errors="replace")
    stderr = err_path.read_text(errors="replace")
    res["stdout_tail"] = stdout[-3000:]
    res["stderr_tail"] = stderr[-3000:]
    data = None
    if js.is_file():
        try:
            data = json.loads(js.read_text())
        except ValueError as exc:
            res["error"] = res["error"] or f"invalid JSON: {exc}"
    res["data"] = data
    if res["error"] is None:
        if proc.returncode != 0:
            detail = (data or {}).get("error") if isinstance(data, dict) else None
            last = [ln for ln in stderr.strip().splitlines() if ln.strip()][-1:] or ["(no stderr)"]
            res["error"] = f"exit status {proc.returncode}: {detail or last[0]}"
        elif data is None:
            res["error"] = "no JSON written"
    if res["error"] is None:
        res["status"] = "ok"
    res["plot_tmp"] = str(png) if png.is_file() and png.read_bytes()[:8] == PNG_MAGIC else None
    log(f"[run_all] {part.name}: {res['status']} in {res['wall_s']:.1f} s"
        + (f" ({res['error']})" if res["error"] else ""), flush=True)
    return res


def machine_info() -> dict:
    import numpy
    import scipy

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "processor\t: ")) and ":" in line:
                value = line.split(":", 1)[1].strip()
                if value and not value.isdigit():
                    cpu = value
                    break
    except OSError:
        cpu = platform.processor() or "unknown"
    try:
        import matplotlib

        mpl = matplotlib.__version__
    except Exception:
        mpl = None
    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    git = {}
    try:
        git["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                                       text=True, timeout=10).stdout.strip() or None
        st = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                            capture_output=True, text=True, timeout=10).stdout
        git["modified_files"] = len([ln for ln in st.splitlines() if ln.strip()])
    except Exception:
        pass
    return {"name": platform.node(), "cpu": cpu, "cores": os.cpu_count(), "cores_usable": affinity,
            "arch": platform.machine(), "platform": platform.platform(), "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "matplotlib": mpl,
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"), "git": git}


def loadavg():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None
