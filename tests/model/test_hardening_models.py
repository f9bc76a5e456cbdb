"""Hostile model files (issue 15, second hardening round: defects 4, 7, 10,
15, 16, 17, 18, 21, 22, 23, 24), in-process and through the command line.

Every bad file must give one line naming the file (a ValueError or OSError
subclass in-process; exit code 2, one stderr line, no traceback and no
output file from ``design --model-file``), before any work: a zip bomb is
refused from its headers without inflating it, a FIFO without blocking.
The fuzz test mutates valid JSON and NPZ model files at random (fixed seed)
and asserts only that.
"""

import io
import json
import os
import subprocess
import sys
import threading
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
import numpy.lib.format as npformat
import pytest
from conftest import two_oscillators

from drake_sparse.common.errors import ModelFileError
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.model_dict import MAX_ENTRY_MAGNITUDE
from drake_sparse.model.model_file import (
    load_lpv_model,
    lpv_model_from_dict,
    save_lpv_model,
)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "model_files" / "mass_spring.json"

# A hang is a failure, not a stuck suite [s].
_TIMEOUT = 20


def _example():
    return json.loads(EXAMPLE.read_text())


def _load_soon(path):
    """load_lpv_model(path) in a thread: its exception (None if it loaded),
    failing the test if it does not return within _TIMEOUT."""
    out = {}

    def run():
        try:
            load_lpv_model(path)
            out["e"] = None
        except BaseException as e:  # noqa: BLE001 - the test inspects it
            out["e"] = e

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(_TIMEOUT)
    if t.is_alive():
        pytest.fail(f"load_lpv_model({path}) still running after "
                    f"{_TIMEOUT} s")
    return out["e"]


def _refused(path, *needles, cls=ModelFileError):
    """The one-line message of load_lpv_model(path), which must raise
    ``cls`` naming the file and every needle."""
    e = _load_soon(path)
    assert isinstance(e, cls), repr(e)
    msg = str(e)
    assert "\n" not in msg, msg
    assert str(path) in msg, msg
    for n in needles:
        assert n in msg, msg
    return msg


def _npy(arr):
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def _write_npz(path, members):
    """An NPZ of ``{name: bytes or array}`` (names without ``.npy``)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in members.items():
            z.writestr(f"{k}.npy", v if isinstance(v, bytes) else _npy(v))
    return path


def _npz_arrays():
    """The arrays of two_oscillators' NPZ model file."""
    m = two_oscillators()
    d = {"format": "drake_sparse.AffineLpvModel", "version": 1,
         **m.to_dict()}
    arrays = {k: np.asarray(v) for k, v in d.items()}
    arrays["parameter_names"] = np.array(list(m.parameter_names), dtype=str)
    return arrays


def _header_only(shape, dtype="<f8"):
    """A .npy member that declares ``shape`` but holds no data."""
    buf = io.BytesIO()
    npformat.write_array_header_1_0(
        buf, {"descr": dtype, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


# --- 4, 18: headers are checked before any array is inflated --------------


def _bomb(path, cols):
    """An NPZ like two_oscillators' whose Bw is 4 x cols zeros, streamed
    through deflate (a few MB on disk)."""
    arrays = _npz_arrays()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED,
                         compresslevel=1) as z:
        for k, v in arrays.items():
            if k != "Bw":
                z.writestr(f"{k}.npy", _npy(v))
        with z.open("Bw.npy", "w", force_zip64=True) as f:
            npformat.write_array_header_1_0(
                f, {"descr": "<f8", "fortran_order": False,
                    "shape": (4, cols)}
            )
            chunk = bytes(2**22)
            left = 4 * cols * 8
            while left > 0:
                f.write(chunk[:left])
                left -= len(chunk)
    return path


def _peak_rss_loading(path):
    """(message, peak resident memory [bytes]) of loading ``path`` in a
    fresh interpreter (tracemalloc would count the untouched pages of
    read_input_bytes's bounded read, which cost no memory)."""
    # VmHWM, not ru_maxrss: the latter keeps the forked pytest's peak
    # across exec.
    code = (
        "import re, sys\n"
        "from drake_sparse.model.model_file import load_lpv_model\n"
        "try:\n"
        "    load_lpv_model(sys.argv[1])\n"
        "except ValueError as e:\n"
        "    print(e)\n"
        "status = open('/proc/self/status').read()\n"
        "print(re.search(r'VmHWM:\\s*(\\d+) kB', status).group(1))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(path)], capture_output=True,
        text=True, timeout=60, env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert r.returncode == 0, r.stderr
    message, rss = r.stdout.strip().splitlines()
    return message, int(rss) * 1024


# Resident memory of an interpreter with numpy and the package imported,
# plus a margin, far below any inflated array of these tests [bytes].
_RSS_LIMIT = 150 * 2**20


@pytest.fixture(scope="module")
def bomb(tmp_path_factory):
    """4 x 9 10^6 float64 zeros as Bw: 288 MB inflated, 1 MB on disk."""
    return _bomb(tmp_path_factory.mktemp("bomb") / "bomb.npz", 9 * 10**6)


def test_npz_bomb_refused_from_headers_without_inflating(bomb):
    # Beyond the cap of a member's declared size (the probe's 3.2 GB bomb
    # reached 6.8 GB of memory and 30 s).
    assert bomb.stat().st_size < 2**21
    t0 = time.monotonic()
    msg = _refused(bomb, "key 'Bw'", "288,000,128 bytes uncompressed",
                   "more than the 268,435,456 accepted")
    assert time.monotonic() - t0 < 5
    message, rss = _peak_rss_loading(bomb)
    assert message == msg
    assert rss < _RSS_LIMIT, rss


def test_npz_inconsistent_header_refused_before_reading(tmp_path):
    # Within the caps (4 x 10^6 float64 = 32 MB) but Dw (8 x 2) says
    # nw = 2: refused from the headers, nothing inflated.
    wide = _bomb(tmp_path / "wide.npz", 10**6)
    msg = _refused(wide, "key 'Dw'[0]: shape (8, 2), expected (8, 1000000)")
    message, rss = _peak_rss_loading(wide)
    assert message == msg
    assert rss < _RSS_LIMIT, rss


def test_npz_header_of_a_huge_shape_refused(tmp_path):
    # (200000, 200000) float64 is 298 GiB: refused, nothing allocated.
    arrays = _npz_arrays()
    arrays["A"] = _header_only((200000, 200000))
    path = _write_npz(tmp_path / "huge.npz", arrays)
    msg = _refused(path, "key 'A'", "shape (200000, 200000) of float64 "
                   "(320,000,000,000 bytes), more than the")
    message, rss = _peak_rss_loading(path)
    assert message == msg
    assert rss < _RSS_LIMIT, rss


def test_npz_truncated_member_refused(tmp_path):
    arrays = _npz_arrays()
    arrays["Cz"] = _header_only((6, 4))
    path = _write_npz(tmp_path / "short.npz", arrays)
    _refused(path, "key 'Cz'", "192 bytes", "holds 0")


def test_npz_pickled_object_array_still_refused(tmp_path):
    arrays = _npz_arrays()
    buf = io.BytesIO()
    np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    arrays["Bw"] = buf.getvalue()
    path = _write_npz(tmp_path / "pickle.npz", arrays)
    _refused(path, "key 'Bw'", "object")


def test_npz_round_trip_still_exact(tmp_path):
    m = two_oscillators()
    back = load_lpv_model(save_lpv_model(m, tmp_path / "m.npz"))
    for k in ("A", "Bu", "Bw", "Cz", "Du", "Dw", "rho_lower", "rho_upper"):
        np.testing.assert_array_equal(getattr(back, k), getattr(m, k))
    assert back.parameter_names == m.parameter_names
    assert back.name == m.name


# --- 7, 17: version, names and strings have exact types and shapes -------


@pytest.mark.parametrize("version", [True, 1.0, "1", [1], 2])
def test_json_version_must_be_the_integer_1(tmp_path, version):
    d = _example()
    d["version"] = version
    path = tmp_path / "v.json"
    path.write_text(json.dumps(d))
    _refused(path, "key 'version'", "the integer 1")


@pytest.mark.parametrize(
    "key, value, needle",
    [
        ("version", np.float64(1.7), "a 0-d integer array"),
        ("version", np.array([1, 1]), "shape (2,), expected ()"),
        ("version", np.True_, "a 0-d integer array"),
        ("version", np.int64(2), "the integer 1"),
        ("parameter_names", np.array("extra_stiffness"),
         "shape (), expected (1,)"),
        ("name", np.array(["a", "b"]), "shape (2,), expected ()"),
        ("format", np.array(3), "a string"),
    ],
)
def test_npz_version_and_names_shapes(tmp_path, key, value, needle):
    arrays = _npz_arrays()
    arrays[key] = value
    path = _write_npz(tmp_path / "v.npz", arrays)
    _refused(path, f"key {key!r}", needle)


def test_dict_version_and_names_checked_without_type_errors():
    for v in (True, 1.0, np.array([1, 1])):
        d = _example()
        d["version"] = v
        with pytest.raises(ModelFileError, match="key 'version'"):
            lpv_model_from_dict(d)
    d = _example()
    d["parameter_names"] = np.array("extra_stiffness")
    with pytest.raises(ModelFileError, match="key 'parameter_names'"):
        lpv_model_from_dict(d)
    d = _example()
    d[1] = 0.0  # a non-string key next to string keys: no TypeError
    with pytest.raises(ModelFileError, match="key 1: unknown"):
        lpv_model_from_dict(d)
    d = _example()
    d["version"] = 1
    assert lpv_model_from_dict(d).nx == 2


# --- 10, 21: FIFOs, devices and directories -------------------------------


def test_fifo_device_and_directory_are_named(tmp_path):
    fifo = tmp_path / "m.json"
    os.mkfifo(fifo)
    _refused(fifo, "a FIFO (named pipe), not a regular file")
    fifo_npz = tmp_path / "m.npz"
    os.mkfifo(fifo_npz)
    _refused(fifo_npz, "a FIFO (named pipe), not a regular file")
    _refused(Path("/dev/zero"), "a character device, not a regular file")
    zero_npz = tmp_path / "zero.npz"
    zero_npz.symlink_to("/dev/zero")
    _refused(zero_npz, "a character device, not a regular file")
    folder = tmp_path / "dir.npz"
    folder.mkdir()
    _refused(folder, "a directory, not a regular file")
    _refused(tmp_path / "missing.npz", "no such file",
             cls=FileNotFoundError)


# --- 15, 16: JSON numbers and nesting --------------------------------------


def test_huge_integer_and_deep_nesting(tmp_path):
    path = tmp_path / "m.json"
    text = EXAMPLE.read_text().replace('"Bw": [[0.0], [1.0]]',
                                       '"Bw": [[0.0], [1' + "0" * 400 + ']]')
    path.write_text(text)
    _refused(path, "an integer of 401 digits")
    path.write_text('{"A": ' + "[" * 100000 + "]" * 100000 + "}")
    _refused(path, "nested too deeply")
    # Shallow enough for the JSON parser, too deep for a matrix stack.
    d = _example()
    deep = 0.0
    for _ in range(900):
        deep = [deep]
    d["Bw"] = deep
    path.write_text(json.dumps(d))
    _refused(path, "key 'Bw'", "nested")


# --- 22: empty dimensions ----------------------------------------------------


def test_empty_dimensions_refused(tmp_path):
    d = _example()
    d["A"] = []
    path = tmp_path / "m.json"
    path.write_text(json.dumps(d))
    _refused(path, "key 'A'", "at least one state")
    d = _example()
    d["Bu"] = [[], []]
    d["Du"] = [[]] * 5
    path.write_text(json.dumps(d))
    _refused(path, "key 'Bu'", "at least one actuator")
    d = _example()
    d["Bw"] = [[], []]
    d["Dw"] = [[]] * 5
    path.write_text(json.dumps(d))
    _refused(path, "key 'Bw'", "at least one disturbance")
    one = np.ones((1, 1))
    kw = dict(A=-one, Bu=one, Bw=one, Cz=one, Du=one, Dw=one)
    for name, kv in [
        ("A", dict(A=np.zeros((0, 0)), Bu=np.zeros((0, 1)),
                   Bw=np.zeros((0, 1)), Cz=np.zeros((1, 0)))),
        ("Bu", dict(Bu=np.zeros((1, 0)), Du=np.zeros((1, 0)))),
    ]:
        with pytest.raises(ValueError, match=f"^{name} must have at least"):
            AffineLpvModel(**{**kw, **kv})
    # No disturbance input stays a valid AffineLpvModel (from_drake's
    # disturbance=None); only a model file, a design's input, refuses it.
    assert AffineLpvModel(**{**kw, "Bw": np.zeros((1, 0)),
                             "Dw": np.zeros((1, 0))}).nw == 0


# --- 23: finite but huge entries --------------------------------------------


@pytest.mark.parametrize("value", [1e308, -1e308, 1e151])
def test_huge_entries_refused_without_warnings(tmp_path, value):
    d = _example()
    d["A"][1][1][0] = value
    path = tmp_path / "m.json"
    path.write_text(json.dumps(d))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _refused(path, "key 'A'[1][1][0]", "magnitude", "1e+150")
    one = np.ones((1, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="^Cz has an entry of magn"):
            AffineLpvModel(A=-one, Bu=one, Bw=one, Cz=value * one,
                           Du=one, Dw=one)
        with pytest.raises(ValueError, match="rho_upper"):
            AffineLpvModel(A=-one, Bu=one, Bw=one, Cz=one, Du=one,
                           Dw=one, rho_lower=[0.0], rho_upper=[value])


def test_entries_at_the_bound_are_accepted():
    d = _example()
    d["Bw"] = [[0.0], [MAX_ENTRY_MAGNITUDE]]
    assert lpv_model_from_dict(d).Bw[0, 1, 0] == MAX_ENTRY_MAGNITUDE


def test_lpv_fit_refuses_huge_samples():
    from drake_sparse.model.fit import lpv_from_samples
    from drake_sparse.model.lpv import LtiMatrices

    def at(r):
        return LtiMatrices(A=np.array([[-1.0 - 1e308 * r]]), Bu=np.eye(1),
                           Bw=np.eye(1), Cz=np.eye(1), Du=np.zeros((1, 1)),
                           Dw=np.zeros((1, 1)))

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"^A of sample 1 .*magnitude"):
            lpv_from_samples([[0.0], [0.5], [1.0]], [at(0), at(.5), at(1)],
                             rho_lower=[0.0], rho_upper=[1.0])


# --- 24: an .npz that is not a zip ------------------------------------------


def test_npz_not_a_zip(tmp_path):
    path = tmp_path / "m.npz"
    path.write_bytes(b"\x80\x04not a zip at all")
    _refused(path, "not an NPZ archive (not a zip file)")
    path.write_bytes(EXAMPLE.read_bytes())
    _refused(path, "not an NPZ archive (not a zip file)")


# --- fuzz ------------------------------------------------------------------


def _mutate_json(rng, text):
    """One random mutation of a JSON model file's text."""
    kind = rng.integers(8)
    d = json.loads(text)
    keys = sorted(d)
    if kind == 0:  # byte flip
        b = bytearray(text.encode())
        i = rng.integers(len(b))
        b[i] = rng.integers(256)
        return bytes(b)
    if kind == 1:  # truncation
        return text.encode()[: rng.integers(len(text))]
    if kind == 2:  # key deletion
        del d[keys[rng.integers(len(keys))]]
    elif kind == 3:  # type swap
        swap = [None, True, "x", {}, [], 1, [[["a"]]], {"A": 1}, 1e308]
        d[keys[rng.integers(len(keys))]] = swap[rng.integers(len(swap))]
    elif kind == 4:  # huge numbers
        k = keys[rng.integers(len(keys))]
        big = rng.choice(["1" + "0" * 400, "1e400", "-1e308", "1e200",
                          "123456789012345678901"])
        return json.dumps({**d, k: "@"}).replace('"@"', f"[[{big}]]").encode()
    elif kind == 5:  # deep nesting
        n = int(rng.choice([50, 900, 5000, 100000]))
        k = keys[rng.integers(len(keys))]
        return json.dumps({**d, k: "@"}).replace(
            '"@"', "[" * n + "]" * n).encode()
    elif kind == 6:  # a shape change
        k = rng.choice(["A", "Bu", "Bw", "Cz", "Du", "Dw"])
        d[k] = np.asarray(d[k]).reshape(-1).tolist()[: rng.integers(1, 5)]
    else:  # a wrong entry
        k = rng.choice(["A", "Bw", "rho_lower", "parameter_names"])
        v = d[k]
        while isinstance(v, list) and v and isinstance(v[0], list):
            v = v[0]
        if isinstance(v, list) and v:
            v[0] = rng.choice(["nan", "", None, True, -1])
    return json.dumps(d).encode()


def _mutate_npz(rng, arrays, raw):
    """One random mutation of an NPZ model file: bytes or a member dict."""
    kind = rng.integers(7)
    keys = sorted(arrays)
    if kind == 0:  # byte flips of the archive
        b = bytearray(raw)
        for _ in range(int(rng.integers(1, 6))):
            b[rng.integers(len(b))] = rng.integers(256)
        return bytes(b)
    if kind == 1:  # truncation
        return raw[: rng.integers(len(raw))]
    members = {k: _npy(v) for k, v in arrays.items()}
    k = keys[rng.integers(len(keys))]
    if kind == 2:  # key deletion
        del members[k]
    elif kind == 3:  # type swap
        swap = [np.array("x"), np.array([1.5, 2.5]), np.array(True),
                np.zeros((2, 2, 2, 2)), np.array(7), np.array([], dtype=str),
                np.array([1 + 2j]), np.zeros((3, 0))]
        members[k] = _npy(swap[rng.integers(len(swap))])
    elif kind == 4:  # huge numbers or shapes
        members[k] = rng.choice([
            _npy(np.full((4, 4), 1e308)),
            _header_only((10**9, 10**9)),
            _header_only((2**62,)),
            _npy(np.array([[np.iinfo(np.int64).max]])),
        ])
    elif kind == 5:  # a member's bytes flipped (its header or data)
        b = bytearray(members[k])
        b[rng.integers(len(b))] = rng.integers(256)
        members[k] = bytes(b)
    else:  # an extra or renamed member
        members[rng.choice(["junk", "A.npy", "../x", "Bw "])] = members[k]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(f"{name}.npy", data)
    return buf.getvalue()


def _fuzz_files(tmp_path, count, seed):
    rng = np.random.default_rng(seed)
    text = EXAMPLE.read_text()
    arrays = _npz_arrays()
    raw = (save_lpv_model(two_oscillators(), tmp_path / "ok.npz")
           .read_bytes())
    for i in range(count):
        if i % 2:
            path = tmp_path / f"f{i}.npz"
            path.write_bytes(_mutate_npz(rng, arrays, raw))
        else:
            path = tmp_path / f"f{i}.json"
            path.write_bytes(_mutate_json(rng, text))
        yield path


def test_fuzz_in_process(tmp_path):
    t0 = time.monotonic()
    refused = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for path in _fuzz_files(tmp_path, 200, seed=15):
            e = _load_soon(path)
            if e is None:
                continue  # a harmless mutation (e.g. in a name)
            refused += 1
            assert isinstance(e, ValueError | OSError), (path, repr(e))
            assert "\n" not in str(e), (path, str(e))
            assert str(path) in str(e), (path, str(e))
    assert refused >= 150
    assert time.monotonic() - t0 < 30


def _cli_design(path, out, cwd):
    return subprocess.Popen(
        [sys.executable, "-m", "drake_sparse.cli", "design",
         "--model-file", str(path), "-o", str(out)],
        cwd=cwd, env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def test_cli_refuses_hostile_model_files(tmp_path, bomb):
    # The defects' files and a few fuzzed ones, run at once (each run is
    # mostly interpreter start-up; a FIFO must not block it).
    files = []
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    files.append((fifo, "a FIFO (named pipe), not a regular file"))
    files.append((bomb, "key 'Bw': 288,000,128 bytes uncompressed"))
    d = _example()
    d["Cz"][0][0] = 1e308
    huge = tmp_path / "huge.json"
    huge.write_text(json.dumps(d))
    files.append((huge, "key 'Cz'[0][0]: magnitude 1e+308 above 1e+150"))
    rng = np.random.default_rng(7)
    fuzz = [p for p in _fuzz_files(tmp_path, 40, seed=16)
            if _load_soon(p) is not None]
    files += [(p, "") for p in rng.choice(fuzz, 3, replace=False)]
    procs = []
    for i, (path, needle) in enumerate(files):
        out = tmp_path / f"out{i}.json"
        procs.append((path, needle, out, _cli_design(path, out, tmp_path)))
    for path, needle, out, proc in procs:
        try:
            _, err = proc.communicate(timeout=300)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"design --model-file {path} hung")
        assert proc.returncode == 2, (path, err)
        assert "Traceback" not in err and "Warning" not in err, err
        # One error line; on a loaded machine the heartbeat may add its
        # "[design] still reading ..." lines.
        lines = [s for s in err.strip().splitlines()
                 if not s.startswith("[design] still ")]
        assert len(lines) == 1, (path, err)
        assert lines[0].startswith("drake-sparse design: error: model file "
                                   f"{path}"), lines[0]
        assert needle in lines[0], lines[0]
        assert not out.exists()


def test_cli_input_names_an_unreadable_model_file(tmp_path):
    # An OSError the loader does not name (a loop of symbolic links)
    # becomes the CLI's one line naming --model-file and the file.
    import copy

    from drake_sparse.cli.arguments import design_defaults, model_from_file

    loop = tmp_path / "loop.json"
    loop.symlink_to(loop)
    with pytest.raises(OSError):
        load_lpv_model(loop)
    args = copy.copy(design_defaults())
    args.model_file = str(loop)
    with pytest.raises(ValueError, match=(
            f"^--model-file: model file {loop}: Too many levels of "
            "symbolic links$")):
        model_from_file(args, design_defaults())
