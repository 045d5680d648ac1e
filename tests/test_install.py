"""chester_qp installed from its wheel into a read-only folder and run by a user who
can write neither there nor in a home folder (a system or container install): it
imports, its command line runs, its kernels compile in memory where the install's
kernel cache is empty, and a kernel cache filled when the package was installed is
loaded from the read-only folder instead of compiled again (chester_qp/jit.py).

The wheel is built and installed once for the module (about 20 s: hatchling in an
isolated build environment, then pip); every check copies that install and makes the
copy read-only. The default run checks the cache with one kernel (a second each); the
slow test runs a 1 s skate in both kinds of install, which compiles all of the skate's
kernels twice (about 35 s each on 2 cores, the two at once).
"""

from __future__ import annotations

import json
import os
import pwd
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import pytest

from chester_qp import jit

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 600.0  # s, per command: far above the ~40 s a cold skate takes on 2 cores

# What jit.py's docstring tells an installer to run to fill the kernel cache.
FILL_SKATE = "import chester_qp as cq; cq.load_scenario('skate').run(duration=0.05)"

# Printed as JSON by every probe: where chester_qp was imported from, and how many
# compiled kernels were loaded from the disk cache or compiled in this process.
KERNEL_STATS = """
import json, sys
from numba.core.registry import CPUDispatcher
kernels = {
    id(v): v
    for name, module in list(sys.modules.items())
    if name.startswith("chester_qp")
    for v in vars(module).values()
    if isinstance(v, CPUDispatcher) and v.signatures
}.values()
stats = {
    "file": cq.__file__,
    "kernels": len(kernels),
    "loaded": sum(sum(k.stats.cache_hits.values()) for k in kernels),
    "compiled": sum(sum(k.stats.cache_misses.values()) for k in kernels),
    "cache_folders": sorted({str(k.stats.cache_path) for k in kernels}),
}
"""
# One small kernel (the bound clamping every QP backend uses), compiled or loaded.
ONE_KERNEL = (
    """
import numpy as np
import chester_qp as cq
from chester_qp.solvers.backend import finite_bounds
_, lo, hi = finite_bounds(2, np.eye(2), np.array([-np.inf, 0.0]), np.array([1.0, np.inf]))
assert lo[0] == -1e30 and hi[1] == 1e30
"""
    + KERNEL_STATS
    + "print(json.dumps(stats))\n"
)
# A 1 s skate, and how long the first step (loading or compiling the kernels) took.
SKATE = (
    """
import time
import numpy as np
import chester_qp as cq
roll = cq.load_scenario("skate").run(duration=1.0)
"""
    + KERNEL_STATS
    + """
stats.update(first_step_s=float(roll.step_time[0]), steps=len(roll.t))
stats.update(finite=bool(np.isfinite(roll.q).all()))
print(json.dumps(stats))
"""
)
# Prints the files it could create (none, if the permissions bind it).
TRY_WRITING = """
import sys
for name in sys.argv[1:]:
    try:
        open(name, "w")
    except PermissionError:
        continue
    print(name)
"""


class Unprivileged:
    """Runs commands as a user whom file permissions bind.

    As root: ``nobody`` if it can run this interpreter (through ``setpriv``, or
    ``setuid`` in the child); otherwise (an interpreter under ``/root``, out of
    nobody's reach) root itself with every capability dropped (``setpriv``), which
    makes the permission bits bind it as they bind any user. Any other user already
    is such a user.
    """

    def __init__(self, workdir: Path, env: dict[str, str]) -> None:
        self.prefix: list[str] = []
        self.preexec = None
        self.how = "the current user"
        if os.geteuid() != 0:
            return
        setpriv = shutil.which("setpriv")
        try:
            nobody = pwd.getpwnam("nobody")
        except KeyError:
            nobody = None
        if nobody is not None:
            uid, gid = nobody.pw_uid, nobody.pw_gid
            if setpriv:
                self.prefix = [setpriv, f"--reuid={uid}", f"--regid={gid}", "--clear-groups"]
            else:

                def become_nobody() -> None:
                    os.setgroups([])
                    os.setgid(gid)
                    os.setuid(uid)

                self.preexec = become_nobody
            self.how = "nobody"
            if self.run([sys.executable, "-c", "import numba, mujoco"], workdir, env).ok:
                return
        self.preexec = None
        if not setpriv:
            pytest.skip(
                "running as root with neither setpriv nor an interpreter that nobody can "
                "run: no way to run the install as a user that file permissions bind"
            )
        self.prefix = [setpriv, "--bounding-set=-all", "--inh-caps=-all", "--no-new-privs"]
        self.how = "root without capabilities"

    def start(self, command: list[str], cwd: Path, env: dict[str, str]) -> subprocess.Popen:
        return start(self.prefix + command, cwd, env, self.preexec)

    def run(self, command: list[str], cwd: Path, env: dict[str, str]) -> Result:
        return Result(self.start(command, cwd, env))


def start(command: list[str], cwd: Path, env: dict[str, str], preexec=None) -> subprocess.Popen:
    return subprocess.Popen(
        command,
        cwd=cwd,
        env=env,
        preexec_fn=preexec,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


class Result:
    """A finished command: its exit status and output."""

    def __init__(self, process: subprocess.Popen) -> None:
        self.stdout, self.stderr = process.communicate(timeout=TIMEOUT)
        self.ok = process.returncode == 0

    def check(self, what: str) -> str:
        assert self.ok, f"{what} failed:\n{self.stdout}\n{self.stderr}"
        return self.stdout

    def json(self, what: str) -> dict:
        return json.loads(self.check(what).splitlines()[-1])


def read_only(folder: Path) -> None:
    """Every file and folder under ``folder`` (and itself) loses its write bits."""
    for path in [folder, *folder.rglob("*")]:
        if not path.is_symlink():
            path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def writable(folder: Path) -> None:
    for path in [folder, *folder.rglob("*")]:
        if not path.is_symlink():
            path.chmod(path.stat().st_mode | stat.S_IWUSR)


class Installs:
    """The wheel installed once (``pristine``, never run), copies of it, and the
    environment the checks run in."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        subprocess.run(
            [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", str(ROOT)]
            + ["-w", str(workdir / "wheel")],
            check=True,
            capture_output=True,
            timeout=TIMEOUT,
        )
        (wheel,) = (workdir / "wheel").glob("chester_qp-*.whl")
        self.pristine = workdir / "pristine"
        subprocess.run(
            [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps"]
            + ["--target", str(self.pristine), str(wheel)],
            check=True,
            capture_output=True,
            timeout=TIMEOUT,
        )
        self.home = workdir / "home"  # a home folder nobody can write in
        self.home.mkdir()
        read_only(self.home)
        self.user = Unprivileged(workdir, self.env(self.pristine))

    def copy(self, name: str) -> Path:
        """A copy of the install, still writable."""
        site = self.workdir / name
        shutil.copytree(self.pristine, site, symlinks=True)
        return site

    def env(self, site: Path) -> dict[str, str]:
        """A fresh environment: no NUMBA_CACHE_DIR, nothing writable in HOME; the
        dependencies from this interpreter's site-packages."""
        paths = sysconfig.get_paths()
        path = [str(site), paths["purelib"], paths["platlib"]]
        return {
            "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
            "HOME": str(self.home),
            "PYTHONPATH": os.pathsep.join(dict.fromkeys(path)),
            "LANG": "C.UTF-8",
            "MUJOCO_GL": "egl",
        }

    def python(self, site: Path, code: str) -> subprocess.Popen:
        """``python -c code`` as the installing user (root, say), the install writable."""
        return start([sys.executable, "-c", code], self.workdir, self.env(site))

    def unprivileged(self, site: Path, *command: str) -> subprocess.Popen:
        """A command as the unprivileged user; ``python`` stands for this interpreter."""
        argv = [sys.executable if c == "python" else c for c in command]
        return self.user.start(argv, self.workdir, self.env(site))


@pytest.fixture(scope="module")
def installs():
    # Not pytest's tmp_path: its parent folder is private to the user running pytest,
    # and nobody must reach the installs.
    workdir = Path(tempfile.mkdtemp(prefix="chester_qp_install_")).resolve()
    try:
        workdir.chmod(0o755)
        yield Installs(workdir)
    finally:
        writable(workdir)
        shutil.rmtree(workdir, ignore_errors=True)


@pytest.fixture(scope="module")
def read_only_runs(installs):
    """The checks of the default run: a read-only install as installed (its kernel
    cache empty), and one whose cache was filled (with one kernel) before it was made
    read-only; their commands run at once."""
    cold, warm = installs.copy("cold"), installs.copy("warm")
    Result(installs.python(warm, ONE_KERNEL)).check("filling the kernel cache")
    read_only(cold)
    read_only(warm)
    bin_script = cold / "bin" / "chester-qp"
    cli = [str(bin_script)] if bin_script.exists() else ["python", "-m", "chester_qp.app.cli"]
    package = cold / "chester_qp"
    files = [cold / "x", package / "x", package / "__pycache__" / "x", installs.home / "x"]
    started = {
        "write": installs.unprivileged(cold, "python", "-c", TRY_WRITING, *map(str, files)),
        "import": installs.unprivileged(
            cold, "python", "-c", "import chester_qp; print(chester_qp.__file__)"
        ),
        "info": installs.unprivileged(cold, *cli, "info"),
        "cold kernel": installs.unprivileged(cold, "python", "-c", ONE_KERNEL),
        "warm kernel": installs.unprivileged(warm, "python", "-c", ONE_KERNEL),
    }
    return {"cold": cold, "warm": warm, **{k: Result(p) for k, p in started.items()}}


def test_the_unprivileged_user_cannot_write_the_install_or_its_home(installs, read_only_runs):
    written = read_only_runs["write"].check("trying to write")
    assert written == "", f"as {installs.user.how}, these could be written: {written}"


def test_a_read_only_install_imports(read_only_runs):
    path = Path(read_only_runs["import"].check("import chester_qp").strip())
    assert path.is_relative_to(read_only_runs["cold"])


def test_a_read_only_install_runs_its_command_line(read_only_runs):
    out = read_only_runs["info"].check("chester-qp info")
    assert "front_right_toe_link" in out and "rear_right_foot" in out


def test_a_read_only_install_compiles_its_kernels_in_memory(read_only_runs):
    run = read_only_runs["cold kernel"].json("a kernel in a read-only install")
    assert Path(run["file"]).is_relative_to(read_only_runs["cold"])
    assert (run["kernels"], run["loaded"], run["compiled"]) == (1, 0, 1), run


def test_a_kernel_cache_filled_at_install_time_loads_read_only(read_only_runs):
    run = read_only_runs["warm kernel"].json("a kernel in a read-only install")
    assert (run["kernels"], run["loaded"], run["compiled"]) == (1, 1, 0), run
    (folder,) = run["cache_folders"]
    assert Path(folder).is_relative_to(read_only_runs["warm"])


@pytest.mark.slow
def test_a_skate_in_a_read_only_install(installs):
    """A 1 s skate as installed (every kernel compiled in memory) and after the cache
    was filled as jit.py's docstring says (every kernel loaded). Slow: the two compile
    the skate's kernels at once (~35 s each on 2 cores)."""
    cold, warm = installs.copy("skate_cold"), installs.copy("skate_warm")
    read_only(cold)
    fill = installs.python(warm, FILL_SKATE)
    cold_run = installs.unprivileged(cold, "python", "-c", SKATE)
    Result(fill).check("filling the kernel cache")
    read_only(warm)
    warm_run = installs.unprivileged(warm, "python", "-c", SKATE)
    runs = {"cold": Result(cold_run).json("the skate"), "warm": Result(warm_run).json("the skate")}
    print({k: f"first step {r['first_step_s']:.2f} s" for k, r in runs.items()})
    for run in runs.values():
        assert run["steps"] == 100 and run["finite"], run
    cold_stats, warm_stats = runs["cold"], runs["warm"]
    assert cold_stats["loaded"] == 0 and cold_stats["compiled"] >= cold_stats["kernels"] > 0
    assert warm_stats["loaded"] == warm_stats["kernels"] > 0 and warm_stats["compiled"] == 0


def test_another_packages_functions_keep_numbas_own_locators():
    def add(a, b):
        return a + b

    assert jit.ReadOnlyCacheLocator.from_function(add, __file__) is None
