"""The kernel cache never kills or cripples a process (issue 12.2): damaged files are rebuilt, an
unwritable cache falls back to a temporary one, model names cannot escape it, and builds are bounded."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy

from bo_ddp_gym import TaylorFlow
from bo_ddp_gym.integrators import build, cache
from bo_ddp_gym.models import CartPole
from bo_ddp_gym.models.base import DynamicsModel

# a fresh process builds or loads CartPole(mass_pole=M) at order 2 and prints its backend and one step
PROBE = ("import warnings, numpy as np; warnings.simplefilter('always');"
         "from bo_ddp_gym import TaylorFlow; from bo_ddp_gym.models import CartPole;"
         "f = TaylorFlow(CartPole(mass_pole={mass}), order=2);"
         "print(f.backend, f.built_now, repr(f.step(np.array([0.1, 2.0, -0.3, 0.5]), np.array([3.0]), 0.07).tolist()))")


def run_probe(cache_dir: Path, mass: float) -> subprocess.CompletedProcess:
    env = dict(os.environ, BODDP_CACHE_DIR=str(cache_dir))
    return subprocess.run([sys.executable, "-c", PROBE.format(mass=mass)], capture_output=True, text=True, env=env,
                          timeout=300)


def files(cache_dir: Path, suffix: str) -> list[Path]:
    return sorted(p for p in cache_dir.iterdir() if p.name.endswith(suffix))


@pytest.mark.parametrize("damage", ["so-truncated-4k", "so-empty", "so-garbage", "c-truncated", "py-truncated",
                                    "manifest-garbage"])
def test_a_damaged_cache_file_is_rebuilt_with_one_warning(tmp_path, damage):
    first = run_probe(tmp_path, 0.31)
    assert first.returncode == 0, first.stderr
    backend, built, step = first.stdout.split(" ", 2)
    assert backend == "c" and built == "True"
    kind, how = damage.split("-", 1)
    target = {"so": files(tmp_path, ".so"), "c": files(tmp_path, ".c"), "py": files(tmp_path, ".py"),
              "manifest": files(tmp_path, f"g{build.GENERATOR_VERSION}.manifest.json")}[kind][0]
    data = target.read_bytes()
    target.write_bytes({"truncated-4k": data[:4096], "empty": b"", "garbage": os.urandom(len(data)),
                        "truncated": data[: len(data) // 2]}[how])
    again = run_probe(tmp_path, 0.31)
    assert again.returncode == 0, again.stderr  # no SIGBUS, no traceback
    assert again.stdout == f"c True {step}"    # rebuilt, compiled again, the same numbers
    assert again.stderr.count("RuntimeWarning") == 1 and "rebuilding" in again.stderr
    clean = run_probe(tmp_path, 0.31)          # and the repaired cache loads silently
    assert clean.stdout == f"c False {step}" and "Warning" not in clean.stderr


def test_two_processes_building_the_same_kernel_at_once(tmp_path):
    env = dict(os.environ, BODDP_CACHE_DIR=str(tmp_path))
    procs = [subprocess.Popen([sys.executable, "-c", PROBE.format(mass=0.37)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    steps = {o[0].split(" ", 2)[2] for o in outs}
    assert len(steps) == 1 and all(o[0].startswith("c ") for o in outs)
    later = run_probe(tmp_path, 0.37)
    assert later.stdout.startswith("c False") and "Warning" not in later.stderr


def test_an_uncreatable_cache_directory_falls_back_to_a_temporary_one(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("BODDP_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(cache, "fallback_cache_dir", lambda: _mkdir(tmp_path / "fallback"))
    cache._WARNED.clear()
    build.clear_loaded()
    with pytest.warns(RuntimeWarning, match="is unusable"):
        flow = TaylorFlow(CartPole(mass_pole=0.41), order=2)
    assert flow.backend == "c" and files(tmp_path / "fallback", ".so")
    build.clear_loaded()


def _mkdir(path: Path) -> Path:
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture
def read_only_dir(tmp_path):
    """A directory on a read-only bind mount (root can write through permission bits, not through this)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    src = tmp_path / "src"
    src.mkdir()
    ok = subprocess.run(["mount", "--bind", str(src), str(ro)], capture_output=True).returncode == 0 and \
        subprocess.run(["mount", "-o", "remount,ro,bind", str(ro)], capture_output=True).returncode == 0
    if not ok:
        subprocess.run(["umount", str(ro)], capture_output=True)
        pytest.skip("needs a read-only bind mount (mount --bind as root)")
    yield src, ro
    subprocess.run(["umount", str(ro)], capture_output=True)


def test_a_read_only_cache_is_used_as_it_is_and_falls_back_when_it_must_write(read_only_dir, tmp_path):
    src, ro = read_only_dir
    first = run_probe(src, 0.43)            # fill the cache through the writable side
    assert first.stdout.startswith("c True")
    assert run_probe(ro, 0.43).stdout == "c False " + first.stdout.split(" ", 2)[2]   # pre-filled: loaded
    with pytest.raises(OSError):
        (ro / "x").write_text("")
    env = dict(os.environ, BODDP_CACHE_DIR=str(ro), TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    other = subprocess.run([sys.executable, "-c", PROBE.format(mass=0.47)], capture_output=True, text=True, env=env,
                           timeout=300)       # not in it: built in the per-user temporary cache
    assert other.returncode == 0 and other.stdout.startswith("c True"), other.stderr
    assert "cannot write the kernel cache" in other.stderr
    assert list((tmp_path / "tmp").glob("bo_ddp_gym-cache-*/*.so"))


class Named(DynamicsModel):
    """ẋ = u, with a name chosen by the test."""

    state_names, control_names = ("p",), ("a",)

    @staticmethod
    def _params():
        import dataclasses

        @dataclasses.dataclass(frozen=True)
        class P:
            k: float = 1.0
        return P

    Params = _params()

    def _vector_field(self, x, u):
        return [sympy.Float(self.params.k) * u[0]]

    x_start = property(lambda self: np.zeros(1))
    x_target = property(lambda self: np.ones(1))
    u_lower = property(lambda self: -np.ones(1))
    u_upper = property(lambda self: np.ones(1))


def named(name: str, field=None) -> DynamicsModel:
    attrs = {"name": name}
    if field is not None:
        attrs["_vector_field"] = lambda self, x, u: field(x, u)
    return type("Model", (Named,), attrs)()


def test_model_names_cannot_escape_the_cache_directory(tmp_path, monkeypatch):
    directory = tmp_path / "cache"
    monkeypatch.setenv("BODDP_CACHE_DIR", str(directory))
    build.clear_loaded()
    for name in ("../escaped", "a/b", ".hidden"):
        flow = TaylorFlow(named(name), order=1, backend="numpy")
        np.testing.assert_allclose(flow.step(np.zeros(1), np.ones(1), 0.5), [0.5])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache"]
    assert all(p.parent == directory and not p.name.startswith(".") for p in directory.iterdir())
    build.clear_loaded()


def test_the_taylor_order_is_bounded():
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    for bad in (0, 9, 20, 2.0, True):
        with pytest.raises(ValueError, match=r"order must be an integer in 1\.\.8"):
            TaylorFlow(CartPole(), order=bad)
    with pytest.raises(ValueError, match=r"order must be an integer in 1\.\.8, got 20"):
        gym.make("BODDP-Car-v0", order=20)


@pytest.mark.parametrize("fn", [sympy.Abs, sympy.sign, lambda e: sympy.Max(e, 0)])
def test_unsupported_functions_fail_at_build_time_naming_the_function_and_the_model(fn, tmp_path, monkeypatch):
    monkeypatch.setenv("BODDP_CACHE_DIR", str(tmp_path))
    build.clear_loaded()
    model = named("kinky", lambda x, u: [fn(u[0] - x[0])])
    name = type(model.vector_field()[0]).__name__
    with pytest.raises(ValueError, match=rf"model 'kinky': its vector field uses {name}.*supported functions: acos"):
        TaylorFlow(model, order=2)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_constants_and_supported_functions_generate(tmp_path, monkeypatch):
    monkeypatch.setenv("BODDP_CACHE_DIR", str(tmp_path))
    build.clear_loaded()
    model = named("smooth", lambda x, u: [sympy.pi * sympy.sin(x[0]) + sympy.E * u[0] + sympy.sqrt(2)])
    flow = TaylorFlow(model, order=1)
    np.testing.assert_allclose(flow.step(np.array([0.3]), np.array([0.2]), 0.1),
                               [0.3 + 0.1 * (np.pi * np.sin(0.3) + np.e * 0.2 + np.sqrt(2))], rtol=1e-14)
    import shutil

    if shutil.which("cc") or shutil.which("gcc"):   # the constants compile (v_sqrt(2.0) did not: numpy fallback)
        assert flow.backend == "c"
    build.clear_loaded()
