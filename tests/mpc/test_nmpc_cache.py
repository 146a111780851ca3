"""The NMPC's on-disk cache of compiled code: reuse without the compiler, corrupt entries
rebuilt, concurrent builders, the folder argument.

One real build per module (horizon 2, one RK4 substep, -O0: the cache, not the speed, is
under test); the tests work on copies of its folder."""

import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from plant import CylinderParams, PneumaticCylinder

from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import NonlinearMPC, SmoothCylinderModel
from mpc.nmpc import jit_cache
from mpc.nmpc.jit_cache import CACHE_ENV, CompiledCache, clear_cache, default_cache_dir, resolve_cache_dir

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

PARAMS = CylinderParams()
FAST = {"jit_options": {"flags": ["-O0"]}}
STATE = PneumaticCylinder(PARAMS, x0=0.2).state


def _build(model, cache_dir):
    return NonlinearMPC(PARAMS, horizon=2, substeps=1, model=model, cache_dir=cache_dir, solver_options=FAST)


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


@pytest.fixture(scope="module")
def built(model, tmp_path_factory):
    """A cache folder with the entries of the small problem, and the move they give."""
    folder = tmp_path_factory.mktemp("nmpc_cache")
    ctl = _build(model, folder)
    assert ctl.jit and all(e.built for e in ctl.cache_entries.values())
    return folder, ctl.step_state(STATE, 210.0), {k: e.key for k, e in ctl.cache_entries.items()}


@pytest.fixture
def cache_copy(built, tmp_path):
    folder, _, _ = built
    copy = tmp_path / "cache"
    shutil.copytree(folder, copy)
    return copy


@pytest.fixture
def compiles(monkeypatch):
    """Record the sources each compiler run was given (the real compiler still runs)."""
    calls: list[set] = []
    real = CompiledCache._compile_all

    def spy(self, todo):
        if todo:
            calls.append(set(todo))
        return real(self, todo)

    monkeypatch.setattr(CompiledCache, "_compile_all", spy)
    return calls


def test_a_second_construction_loads_the_cached_libraries_without_the_compiler(model, built, cache_copy,
                                                                               compiles):
    _, u_first, keys = built
    ctl = _build(model, cache_copy)
    assert compiles == []
    assert {k: e.built for k, e in ctl.cache_entries.items()} == {"rti": False, "ipopt": False}
    assert {k: e.key for k, e in ctl.cache_entries.items()} == keys
    assert all(e.path.parent == cache_copy for e in ctl.cache_entries.values())
    assert ctl.step_state(STATE, 210.0) == pytest.approx(u_first, abs=1e-9)
    assert ctl.last_record.success


def test_a_warm_construction_skips_generating_the_sources_through_the_index(model, built, cache_copy,
                                                                           compiles, monkeypatch):
    from mpc.nmpc import compiled

    _, u_first, keys = built

    def no_sources(*args, **kwargs):
        raise AssertionError("the sources were generated")

    monkeypatch.setattr(compiled, "_sources", no_sources)
    ctl = _build(model, cache_copy)
    assert compiles == [] and {k: e.key for k, e in ctl.cache_entries.items()} == keys
    assert ctl.step_state(STATE, 210.0) == pytest.approx(u_first, abs=1e-9)
    # without the index the entries are found by the hash of the regenerated sources
    monkeypatch.undo()
    for index in cache_copy.glob("*.index.json"):
        index.unlink()
    ctl = _build(model, cache_copy)
    assert compiles == [] and {k: e.key for k, e in ctl.cache_entries.items()} == keys
    assert len(list(cache_copy.glob("*.index.json"))) == 1  # written again


def test_a_new_process_finds_the_entries_by_the_hash_of_the_same_source(built, cache_copy):
    code = ("import sys; from plant import CylinderParams; from mpc.nmpc import NonlinearMPC; "
            "c = NonlinearMPC(CylinderParams(), horizon=2, substeps=1, cache_dir=sys.argv[1], "
            "solver_options={'jit_options': {'flags': ['-O0']}}); "
            "print(sorted((k, e.key, e.built) for k, e in c.cache_entries.items()))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[2]),
                                                       os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", code, str(cache_copy)], capture_output=True, text=True,
                         env=env, check=True).stdout
    _, _, keys = built
    assert out.strip().splitlines()[-1] == str(sorted((k, v, False) for k, v in keys.items()))


@pytest.mark.parametrize("damage", ["truncated", "manifest of another key", "no manifest"])
def test_a_corrupt_entry_is_rebuilt_and_the_others_reused(model, built, cache_copy, compiles, damage):
    _, u_first, keys = built
    lib, manifest = cache_copy / f"{keys['rti']}.so", cache_copy / f"{keys['rti']}.json"
    if damage == "truncated":
        lib.write_bytes(lib.read_bytes()[: lib.stat().st_size // 2])
    elif damage == "manifest of another key":
        meta = json.loads(manifest.read_text())
        manifest.write_text(json.dumps(dict(meta, key=keys["ipopt"])))
    else:
        manifest.unlink()
    ctl = _build(model, cache_copy)
    assert compiles == [{keys["rti"]}]  # only the damaged entry
    assert ctl.cache_entries["rti"].built and not ctl.cache_entries["ipopt"].built
    assert CompiledCache(cache_copy, flags=("-O0",)).is_valid(keys["rti"])
    assert ctl.step_state(STATE, 210.0) == pytest.approx(u_first, abs=1e-9)


def test_a_library_that_does_not_load_is_rebuilt(model, built, cache_copy, compiles, caplog):
    # garbage with a manifest that matches it: passes the digest check, fails to load
    _, u_first, keys = built
    lib = cache_copy / f"{keys['ipopt']}.so"
    lib.write_bytes(b"not a shared library")
    manifest = cache_copy / f"{keys['ipopt']}.json"
    meta = json.loads(manifest.read_text())
    manifest.write_text(json.dumps(dict(meta, sha256=jit_cache._sha256_file(lib))))
    ctl = _build(model, cache_copy)
    assert compiles == [{keys["ipopt"]}]
    assert "failed to load" in caplog.text
    assert ctl.step_state(STATE, 210.0) == pytest.approx(u_first, abs=1e-9)


SOURCE = "int pneumatic_mpc_cache_test(void) { return 42; }\n"


def test_two_threads_building_one_entry_compile_it_once(tmp_path, compiles):
    cache = CompiledCache(tmp_path, flags=("-O0",))
    results, errors = [], []

    def build():
        try:
            results.append(cache.entries({"lib": SOURCE})["lib"])
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=build) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(results) == 2
    assert len(compiles) == 1 and sorted(r.built for r in results) == [False, True]
    key = cache.key(SOURCE)
    assert cache.is_valid(key)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{key}{s}" for s in (".json", ".lock", ".so"))


def test_two_processes_building_one_entry_end_with_one_valid_entry(tmp_path):
    code = ("import sys; from pathlib import Path; from mpc.nmpc.jit_cache import CompiledCache; "
            "e = CompiledCache(Path(sys.argv[1]), flags=('-O0',)).entries({'lib': sys.argv[2]})['lib']; "
            "print(e.built)")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[2]),
                                                       os.environ.get("PYTHONPATH", "")]))
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path), SOURCE], stdout=subprocess.PIPE,
                              text=True, env=env) for _ in range(2)]
    outs = [p.communicate()[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sorted(o[-1] for o in outs) == ["False", "True"]  # the lock: one compiled, one waited
    cache = CompiledCache(tmp_path, flags=("-O0",))
    key = cache.key(SOURCE)
    assert cache.is_valid(key)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{key}{s}" for s in (".json", ".lock", ".so"))


def test_another_method_or_problem_is_another_entry_keyed_by_its_source(model, built, cache_copy, compiles):
    # the condensed RTI's library holds its linearisation, sqpmethod's its own functions: two
    # sources, two entries; the cold start's IPOPT library is the same source, found again
    _, u_first, keys = built
    old = NonlinearMPC(PARAMS, horizon=2, substeps=1, model=model, cache_dir=cache_copy, solver_options=FAST,
                       solver="rti-sqp")
    assert old.cache_entries["rti"].key != keys["rti"] and old.cache_entries["rti"].built
    assert old.cache_entries["ipopt"].key == keys["ipopt"] and not old.cache_entries["ipopt"].built
    assert len(compiles) == 1 and len(compiles[0]) == 1                 # only sqpmethod's library compiled
    assert old.step_state(STATE, 210.0) == pytest.approx(u_first, abs=1e-3)   # the same cold start
    other = NonlinearMPC(PARAMS, horizon=2, substeps=1, model=model, cache_dir=cache_copy, solver_options=FAST,
                         lam=5.0)                                       # another problem: new entries
    assert {k: e.key for k, e in other.cache_entries.items()}.keys() == keys.keys()
    assert all(other.cache_entries[k].key != keys[k] for k in keys)


def test_the_key_follows_the_source_and_the_flags(tmp_path):
    a, b = CompiledCache(tmp_path, flags=("-O0",)), CompiledCache(tmp_path, flags=("-O2",))
    assert a.key(SOURCE) == CompiledCache(tmp_path, flags=("-O0",)).key(SOURCE)
    assert a.key(SOURCE) != b.key(SOURCE) and a.key(SOURCE) != a.key(SOURCE + " ")


def test_the_cache_folder_comes_from_the_argument_the_environment_or_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "env"))
    assert default_cache_dir() == tmp_path / "env"
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "pneumatic-mpc" / "nmpc"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "pneumatic-mpc" / "nmpc"
    made = resolve_cache_dir(tmp_path / "new" / "folder")
    assert made.is_dir() and made == tmp_path / "new" / "folder"


def test_a_bad_cache_folder_raises_a_named_error(model, tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for bad, exc, msg in [(123, MPCTypeError, r"^cache_dir must be a str, an os.PathLike or None"),
                          ("", MPCValueError, r"^cache_dir must be a non-empty folder path"),
                          (a_file, MPCValueError, r"^cache_dir must be a folder, got the existing file"),
                          (a_file / "sub", MPCValueError, r"^cache_dir .* cannot be created")]:
        with pytest.raises(exc, match=msg):
            resolve_cache_dir(bad)
        with pytest.raises(exc, match=msg):
            NonlinearMPC(PARAMS, horizon=2, model=model, jit=False, cache_dir=bad)


def test_clear_cache_removes_the_entries(cache_copy):
    n = len(list(cache_copy.iterdir()))
    assert clear_cache(cache_copy) == n and list(cache_copy.iterdir()) == []


def test_the_cache_command_prints_the_folder_and_clears_it(cache_copy, capsys):
    from mpc.nmpc.__main__ import main

    n = len(list(cache_copy.iterdir()))
    assert n > 0
    assert main(["cache", "--cache-dir", str(cache_copy)]) == 0
    assert capsys.readouterr().out.strip() == str(cache_copy.absolute())
    assert len(list(cache_copy.iterdir())) == n                  # --where touches nothing
    assert main(["cache", "--clear", "--cache-dir", str(cache_copy)]) == 0
    assert capsys.readouterr().out.strip() == f"removed {n} files from {cache_copy.absolute()}"
    assert list(cache_copy.iterdir()) == []
