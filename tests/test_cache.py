"""The cache stays bounded (fprepro.eval.cache): another version's entries are pruned, the current version's
kept, nothing outside FPREPRO_CACHE or unrecognised is touched."""
import pytest

from fprepro.eval import cache
from fprepro.experiments import sweep
from fprepro.eval.recording import recording_version
from fprepro.localization.dataset import dataset_version
from fprepro.paths import kit_version, name_version, versioned_name

OTHER = "0123456789abcdef"          # a version of the code that is not this checkout's


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("FPREPRO_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _write(path, size: int):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x" * size)
    return path


def test_versioned_names_carry_their_version():
    name = versioned_name(kit_version(), "3f2a.pkl")
    assert name_version(name) == kit_version() and name_version("hm3d_1-0123456789abcdef.npz") is None


def test_another_versions_entries_are_pruned_the_current_versions_kept(root, tmp_path):
    """A real current-version entry (SetupCache._on_disk) and one of each kind per version; the other
    version's, and the names of before entries carried their version, go; nothing else does."""
    kept_entry = sweep.SetupCache()._on_disk("fits", {"kind": "test"}, lambda: [1.5, 2.5])
    current = {"prepared": kit_version(), "fits": kit_version(), "recordings": recording_version(),
               "retrieval": dataset_version()}
    keep = [*(root / "fits").iterdir(),
            _write(root / "prepared" / versioned_name(current["prepared"], "aa.pkl"), 300),
            _write(root / "recordings" / versioned_name(current["recordings"], "hm3d_1-bb.npz"), 200),
            _write(root / "retrieval" / versioned_name(current["retrieval"], "scans-cc.npz"), 100),
            _write(root / "prepared" / f"{versioned_name(OTHER, 'dd.pkl')}.4242.tmp", 50),   # being written
            _write(root / "recordings" / versioned_name(OTHER, "hm3d_1-ee.4242.tmp.npz"), 50),
            _write(root / "gallery" / "architectural_5003.png", 70),                      # not versioned
            _write(root / "prepared" / "notes.txt", 10)]                                   # not the kit's
    gone = [_write(root / "prepared" / versioned_name(OTHER, "aa.pkl"), 5000),
            _write(root / "fits" / versioned_name(OTHER, "ff.pkl"), 400),
            _write(root / "recordings" / versioned_name(OTHER, "hm3d_1-bb.npz"), 900),
            _write(root / "retrieval" / versioned_name(OTHER, "scans-cc.npz"), 800),
            _write(root / "prepared" / "19a95838a82ec5e8.pkl", 700),                       # before versions
            _write(root / "recordings" / "hm3d_5-7d9765711338698f.npz", 600),
            _write(root / "retrieval" / "scans-0011223344556677.npz", 500)]
    before, freed = cache.cache_size(), sum(p.stat().st_size for p in gone)
    assert before == sum(p.stat().st_size for p in keep) + freed
    assert cache.prune_cache() == (len(gone), freed) == (7, 8900)
    assert all(p.exists() for p in keep) and not any(p.exists() for p in gone)
    assert cache.cache_size() == before - freed
    assert cache.prune_cache() == (0, 0), "a second prune finds nothing"
    assert sweep.SetupCache()._on_disk("fits", {"kind": "test"}, lambda: pytest.fail("rebuilt")) == kept_entry


def test_prune_never_leaves_the_cache(root, tmp_path):
    """A stale-looking file behind a linked folder or a linked entry lies outside the cache: kept."""
    outside = _write(tmp_path / "elsewhere" / versioned_name(OTHER, "aa.pkl"), 100)
    root.mkdir(parents=True)
    (root / "prepared").symlink_to(outside.parent, target_is_directory=True)
    _write(root / "fits" / "x", 1).unlink()
    (root / "fits" / versioned_name(OTHER, "bb.pkl")).symlink_to(outside)
    assert cache.prune_cache() == (0, 0)
    assert outside.exists() and (root / "fits" / versioned_name(OTHER, "bb.pkl")).is_symlink()


def test_an_entry_pruned_under_a_reader_is_built_again(root):
    """Another version's process whose entry is pruned between runs builds it again instead of failing."""
    setup = sweep.SetupCache()
    assert setup._on_disk("fits", {"kind": "gone"}, lambda: "first") == "first"
    for p in (root / "fits").iterdir():
        p.unlink()
    assert setup._on_disk("fits", {"kind": "gone"}, lambda: "again") == "again"


def test_the_reports_say_what_was_pruned_and_what_is_left(root):
    _write(root / "prepared" / versioned_name(OTHER, "aa.pkl"), 2_500_000)
    _write(root / "prepared" / versioned_name(kit_version(), "aa.pkl"), 1_200_000)
    assert cache.prune_report() == f"cache {root}: 1 file(s) of other versions pruned, 2.5 MB freed"
    assert cache.size_report() == f"cache {root}: 1.2 MB"


def test_processes_side_by_side_build_a_missing_entry_once(tmp_path, monkeypatch):
    """Two processes that want the same missing entry: the second waits on the first's lock and reads what it
    wrote (each build appends a line to a log; one line means one build)."""
    import subprocess
    import sys
    monkeypatch.setenv("FPREPRO_CACHE", str(tmp_path / "cache"))
    log = tmp_path / "builds.log"
    code = ("import time, sys\n"
            "from fprepro.experiments.sweep import SetupCache\n"
            "def build():\n"
            f"    open({str(log)!r}, 'a').write('built\\n'); time.sleep(2.0); return {{'value': 42}}\n"
            "print(SetupCache()._on_disk('prepared', {'kind': 'lock-test'}, build)['value'])\n")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert outs == ["42", "42"] and all(p.returncode == 0 for p in procs)
    assert log.read_text().splitlines() == ["built"]
