"""The "ROS install" the conformance suite (test/ros2/) runs against, on a pip-only machine.

    python tools/ros2_install.py VENV [--upstream DIR] [--prefix DIR]

The PyPI wheels have no `ros2` command and no launch system. The unmodified upstream ros2cli,
launch, launch_ros, osrf_pycommon and rosidl_runtime_py sources (archives in
<repo>/../shared/upstream, or $BOOM_SLOPE_UPSTREAM) are installed into a prefix of their own beside
the venv (default VENV-ros2/tools), never into the venv: they are test tools, and the product must
not import them. composition_interfaces (which launch_ros imports) is built there with the wheels'
ament_cmake and rosidl. Then colcon builds boom_slope and boom_slope_msgs into VENV-ros2/ws/install.

Quick when nothing changed: the tools are rebuilt only when an archive changes (a stamp), and colcon
rebuilds the workspace incrementally. Writes VENV-ros2/env.json: the environment in which `ros2`
runs boom_slope (what `source install/setup.bash` would give, plus the tools' prefix).

Exit code 0, or 3 with one line saying why when the upstream folder is absent (nothing to test).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SKIP = 3

# Package folders inside the archives, installed with pip in this order (each needs the ones above).
PIP_PACKAGES = (
    "osrf_pycommon",
    "rosidl_runtime_py",
    "launch/launch", "launch/launch_xml", "launch/launch_yaml",
    "ros2cli/ros2cli",
    "ros2cli/ros2pkg", "ros2cli/ros2run", "ros2cli/ros2node", "ros2cli/ros2service", "ros2cli/ros2param",
    "ros2cli/ros2topic", "ros2cli/ros2lifecycle", "ros2cli/ros2interface",
    "launch_ros/launch_ros", "launch_ros/ros2launch",
)
# The tools' PyPI dependencies that the project's own set lacks.
PYPI_DEPS = ("psutil", "argcomplete")
CMAKE_PACKAGES = ("rcl_interfaces/composition_interfaces",)


def say(text: str) -> None:
    print(f"[ros2 install] {text}", flush=True)


def run(cmd: list[str], log: Path, env: dict | None = None, cwd: Path | None = None) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        code = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd).returncode
    if code != 0:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-40:])
        raise SystemExit(f"{tail}\n[ros2 install] failed ({code}): {' '.join(cmd)}\n[ros2 install] log: {log}")


def upstream_dir(given: str | None) -> Path:
    return Path(given or os.environ.get("BOOM_SLOPE_UPSTREAM") or REPO.parent / "shared" / "upstream")


def archives(upstream: Path) -> list[Path]:
    return sorted(upstream.glob("*.tar.gz"))


def stamp_of(paths: list[Path]) -> str:
    h = hashlib.sha256()
    for path in paths:
        h.update(path.name.encode())
        h.update(str(path.stat().st_size).encode())
        with open(path, "rb") as f:
            h.update(hashlib.sha256(f.read()).digest())
    h.update(repr((PIP_PACKAGES, PYPI_DEPS, CMAKE_PACKAGES)).encode())
    return h.hexdigest()


def site_packages(prefix: Path, python: Path) -> Path:
    version = subprocess.run([str(python), "-c", "import sys; print(f'{sys.version_info[0]}.{sys.version_info[1]}')"],
                             capture_output=True, text=True, check=True).stdout.strip()
    return prefix / "lib" / f"python{version}" / "site-packages"


def build_tools(venv: Path, upstream: Path, tools: Path) -> None:
    python = venv / "bin" / "python"
    src = tools / "src"
    shutil.rmtree(tools, ignore_errors=True)
    src.mkdir(parents=True)
    for archive in archives(upstream):
        with tarfile.open(archive) as tar:
            tar.extractall(src, filter="data") if sys.version_info >= (3, 12) else tar.extractall(src)
    pip = [str(python), "-m", "pip", "--disable-pip-version-check", "install", "--prefix", str(tools)]
    say(f"installing {', '.join(PYPI_DEPS)} from PyPI into {tools}")
    run([*pip, *PYPI_DEPS], tools / "logs" / "pip-deps.log")
    say(f"installing {len(PIP_PACKAGES)} upstream packages (ros2cli and its verbs, launch, launch_ros, ...)")
    for package in PIP_PACKAGES:
        folder = src / package
        if not (folder / "setup.py").exists():
            raise SystemExit(f"[ros2 install] {folder} is not in the upstream archives of {upstream}")
        run([*pip, "--no-deps", "--no-build-isolation", str(folder)],
            tools / "logs" / f"pip-{package.replace('/', '-')}.log")
    env = dict(os.environ)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["AMENT_PREFIX_PATH"] = f"{tools}{os.pathsep}{venv}"
    env["CMAKE_PREFIX_PATH"] = f"{tools}{os.pathsep}{venv}"
    env.pop("PYTHONPATH", None)
    for package in CMAKE_PACKAGES:
        say(f"building {package.split('/')[-1]} with the wheels' ament_cmake and rosidl (about a minute)")
        build = tools / "build" / package.split("/")[-1]
        build.mkdir(parents=True)
        run(["cmake", str(src / package), f"-DCMAKE_INSTALL_PREFIX={tools}", f"-DPython3_EXECUTABLE={python}",
             "-DBUILD_TESTING=OFF", "-DCMAKE_BUILD_TYPE=Release"], build / "cmake.log", env, build)
        run(["cmake", "--build", ".", "--parallel", str(max(1, os.cpu_count() or 1))], build / "build.log", env, build)
        run(["cmake", "--install", "."], build / "install.log", env, build)


def colcon_build(venv: Path, tools: Path, ws: Path) -> None:
    env = dict(os.environ)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["AMENT_PREFIX_PATH"] = str(venv)
    env["CMAKE_PREFIX_PATH"] = str(venv)
    env.pop("PYTHONPATH", None)
    say(f"colcon build of boom_slope and boom_slope_msgs into {ws / 'install'}")
    run([str(venv / "bin" / "colcon"), "--log-base", str(ws / "log"), "build", "--base-paths", str(REPO),
         str(REPO / "msg_defs"), "--build-base", str(ws / "build"), "--install-base", str(ws / "install"),
         "--cmake-args", "-DBUILD_TESTING=OFF", f"-DPython3_EXECUTABLE={venv / 'bin' / 'python'}"],
        ws / "colcon.log", env, REPO)


def sourced_environment(venv: Path, tools: Path, ws: Path) -> dict[str, str]:
    """What `source install/setup.bash` adds, on top of the tools' prefix and the venv."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH")}
    env["PATH"] = f"{tools / 'bin'}{os.pathsep}{venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}"
    env["AMENT_PREFIX_PATH"] = f"{tools}{os.pathsep}{venv}"
    env["PYTHONPATH"] = str(site_packages(tools, venv / "bin" / "python"))
    script = (f"source {ws / 'install' / 'setup.bash'} >/dev/null && "
              f"{venv / 'bin' / 'python'} -c 'import json, os; print(json.dumps(dict(os.environ)))'")
    out = subprocess.run(["bash", "-c", script], capture_output=True, text=True, env=env, check=True).stdout
    sourced = json.loads(out)
    keep = ("PATH", "PYTHONPATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "LD_LIBRARY_PATH", "COLCON_PREFIX_PATH")
    return {k: sourced[k] for k in keep if k in sourced}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("venv", type=Path)
    parser.add_argument("--upstream", default=None, help="folder of the upstream archives "
                        "(default $BOOM_SLOPE_UPSTREAM, else <repo>/../shared/upstream)")
    parser.add_argument("--prefix", type=Path, default=None, help="where to build (default VENV-ros2)")
    args = parser.parse_args(argv)
    venv = args.venv.resolve()
    root = (args.prefix or Path(f"{venv}-ros2")).resolve()
    upstream = upstream_dir(args.upstream)
    found = archives(upstream) if upstream.is_dir() else []
    if not found:
        print(f"[ros2 install] skipped: no upstream ROS 2 tool archives in {upstream} (set BOOM_SLOPE_UPSTREAM "
              "to the folder of ros2cli, launch, launch_ros, ... archives)", flush=True)
        return SKIP
    tools, ws = root / "tools", root / "ws"
    stamp = stamp_of(found)
    stamp_file = tools / ".stamp"
    if stamp_file.exists() and stamp_file.read_text() == stamp:
        say(f"upstream tools up to date in {tools}")
    else:
        build_tools(venv, upstream, tools)
        stamp_file.write_text(stamp)
    colcon_build(venv, tools, ws)
    env = sourced_environment(venv, tools, ws)
    (root / "env.json").write_text(json.dumps({"env": env, "tools": str(tools), "ws": str(ws),
                                               "upstream": str(upstream)}, indent=1))
    say(f"ready: {root / 'env.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
