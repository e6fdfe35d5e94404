"""Converting original `torch.save` demonstration files into LeRobot datasets."""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_drail.data.load import load_expert_transitions
from lerobot_drail.data.writer import dataset_features
from lerobot_drail.scripts import convert as convert_cmd

EPISODE_LENGTHS = (7, 12, 5)


def original_dict(dtype=torch.float32, obs_dim=6, action_dim=2, seed=0, success=True, trailing=0) -> dict:
    """A small file in the original format: three episodes (+ `trailing` unfinished steps)."""
    g = torch.Generator().manual_seed(seed)
    n = sum(EPISODE_LENGTHS) + trailing
    done = torch.zeros(n, dtype=dtype)
    ends = np.cumsum(EPISODE_LENGTHS) - 1
    done[torch.as_tensor(ends)] = 1.0
    data = {
        "obs": torch.randn(n, obs_dim, generator=g, dtype=dtype),
        "next_obs": torch.randn(n, obs_dim, generator=g, dtype=dtype),
        "actions": torch.rand(n, action_dim, generator=g, dtype=dtype) * 2 - 1,
        "done": done,
        "ep_dist": torch.rand(n, generator=g, dtype=dtype),
    }
    if success:
        found = torch.zeros(n, dtype=dtype)
        found[ends[0] - 2 : ends[0] + 1] = 1.0  # episode 0 reaches the goal, then episode 2
        found[ends[2]] = 1.0
        data["ep_found_goal"] = found
    return data


def run_cli(argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        convert_cmd.main(argv)
        raise SystemExit(0)
    captured = capsys.readouterr()
    return exc.value.code or 0, captured.out, captured.err


def test_round_trip(tmp_path, capsys, maze_task):
    data = original_dict()
    src = tmp_path / "maze2d_test.pt"
    torch.save(data, src)
    root = tmp_path / "out" / "maze_conv"
    code, out, err = run_cli(["--task=maze", f"--source={src}", f"--root={root}"], capsys)
    assert code == 0, err
    assert "episodes: 3" in out and "lerobot_drail/maze_maze2d_test" in out

    loaded = load_expert_transitions(root, task=maze_task, trim_at_success=False)
    assert torch.equal(loaded.obs, data["obs"]) and torch.equal(loaded.actions, data["actions"])
    assert loaded.n_episodes == 3
    lengths = torch.bincount(loaded.episode_index).tolist()
    assert lengths == list(EPISODE_LENGTHS)

    # next.done / next.success equal the file's done / ep_found_goal, frame by frame.
    import pyarrow.parquet as pq

    table = pq.read_table(sorted((root / "data").glob("*/*.parquet"))[0])
    assert table.column("next.done").to_numpy().astype(float).tolist() == data["done"].tolist()
    assert table.column("next.success").to_numpy().astype(float).tolist() == data["ep_found_goal"].tolist()
    # trimming at success keeps episodes 0 and 2 up to their first success
    trimmed = load_expert_transitions(root, task=maze_task)
    assert trimmed.n_episodes == 2 and len(trimmed) == (EPISODE_LENGTHS[0] - 2) + EPISODE_LENGTHS[2]

    # Same schema as a recorded dataset; the card names the file and its sha256.
    info = json.loads((root / "meta" / "info.json").read_text())
    expected = dataset_features(maze_task)
    for key, feature in expected.items():
        assert info["features"][key]["dtype"] == feature["dtype"]
        assert tuple(info["features"][key]["shape"]) == feature["shape"]
    assert info["fps"] == maze_task.fps and info["robot_type"] == maze_task.robot_type
    card = (root / "README.md").read_text()
    assert hashlib.sha256(src.read_bytes()).hexdigest() in card and "maze2d_test.pt" in card
    assert "not recorded with `lerobot_drail`'s scripted expert" in card
    assert "Scripted-expert demonstrations" not in card
    assert "`ep_dist`" in card  # other ep_* keys are listed as not stored
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["maze_conv"]  # no temp folder left


def test_float64_without_success_and_trailing_steps(tmp_path, capsys, maze_task):
    data = original_dict(dtype=torch.float64, success=False, trailing=4)
    src = tmp_path / "sine64.pt"
    torch.save(data, src)
    root = tmp_path / "conv"
    code, _, err = run_cli(["--task=maze", f"--source={src}", f"--root={root}"], capsys)
    assert code == 0, err
    assert "warning: dropped the 4 transition(s) after the last done" in err
    n = sum(EPISODE_LENGTHS)
    loaded = load_expert_transitions(root, trim_at_success=False)
    assert loaded.obs.dtype == torch.float32
    assert torch.equal(loaded.obs, data["obs"][:n].float())
    assert torch.equal(loaded.actions, data["actions"][:n].float())
    card = (root / "README.md").read_text()
    assert "no `ep_found_goal` key" in card and "float64" in card and "4 transition(s)" in card
    # without ep_found_goal nothing succeeds, so trimming at success finds nothing
    with pytest.raises(ValueError, match="no episode ever reaches next.success"):
        load_expert_transitions(root)


PAYLOAD_CALLS: list[str] = []


def _payload(tag: str) -> str:
    PAYLOAD_CALLS.append(tag)
    return tag


class _RunsCode:
    """Pickles as a call of `_payload`: an unsafe loader would run it."""

    def __reduce__(self):
        return (_payload, ("ran",))


def _write_variants(tmp_path: Path) -> dict[str, Path]:
    def save(name: str, obj) -> Path:
        path = tmp_path / f"{name}.pt"
        torch.save(obj, path)
        return path

    base = original_dict()
    variants = {
        "missing": save("missing", {k: v for k, v in base.items() if k != "next_obs"}),
        "length": save("length", {**base, "actions": base["actions"][:-1]}),
        "dims": save("dims", original_dict(obs_dim=4)),
        "action_dims": save("action_dims", original_dict(action_dim=3)),
        "nan": save(
            "nan", {**base, "obs": base["obs"].clone().index_fill_(0, torch.tensor([3]), float("nan"))}
        ),
        "inf": save(
            "inf",
            {**base, "actions": base["actions"].clone().index_fill_(0, torch.tensor([1]), float("inf"))},
        ),
        "no_done": save("no_done", {**base, "done": torch.zeros_like(base["done"])}),
        "no_rows": save("no_rows", {k: v[:0] for k, v in base.items()}),
        "code": save("code", {**base, "obs": _RunsCode()}),
        "not_dict": save("not_dict", [base["obs"]]),
    }
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    text = tmp_path / "text.pt"
    text.write_text("obs,actions\n1,2\n")
    broken = tmp_path / "broken.pt"
    with zipfile.ZipFile(broken, "w") as z:
        z.writestr("archive/data.pkl", b"not a pickle")
    variants.update(empty=empty, text=text, broken=broken)
    return variants


def test_malformed_files_give_one_line_errors(tmp_path, capsys):
    files = _write_variants(tmp_path)
    expectations = {
        "missing": ["lacks the key(s) next_obs"],
        "length": ["length mismatch", "actions 23"],
        "dims": ["'obs' has dim 4", "task maze has obs_dim 6"],
        "action_dims": ["'actions' has dim 3", "action_dim 2"],
        "nan": ["'obs' has NaN/Inf", "first at index 3"],
        "inf": ["'actions' has NaN/Inf", "first at index 1"],
        "no_done": ["no episode boundary"],
        "no_rows": ["holds no transitions"],
        "code": ["needs arbitrary code", "weights-only"],
        "not_dict": ["expected a dict of tensors"],
        "empty": ["is empty"],
        "text": ["is not a torch archive"],
        "broken": ["not a readable torch archive"],
        "absent": ["does not exist"],
    }
    files["absent"] = tmp_path / "absent.pt"
    out = tmp_path / "datasets" / "never"
    for name, needles in expectations.items():
        code, _, err = run_cli(["--task=maze", f"--source={files[name]}", f"--root={out}"], capsys)
        lines = [line for line in err.strip().splitlines() if line.strip()]
        assert code == 2, (name, err)
        assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, (name, err)
        for needle in needles:
            assert needle in lines[0], (name, lines[0])
        assert not (tmp_path / "datasets").exists(), name


def test_weights_only_never_runs_the_pickle(tmp_path, capsys):
    path = tmp_path / "code.pt"
    torch.save({"obs": _RunsCode()}, path)
    PAYLOAD_CALLS.clear()
    code, _, err = run_cli(["--task=maze", f"--source={path}", f"--root={tmp_path / 'o'}"], capsys)
    assert code == 2 and "needs arbitrary code" in err
    assert PAYLOAD_CALLS == []  # the payload was never called
    assert not (tmp_path / "o").exists()
    torch.load(path, weights_only=False)  # the file really does run code when loaded unsafely
    assert PAYLOAD_CALLS == ["ran"]


def _hostile_archive(path: Path, numel: int, compressed: bool) -> Path:
    """A torch archive of one 1-element tensor whose storage is patched to declare `numel`
    float32 elements; with `compressed` its data member really holds them, as deflated zeros."""
    import io

    buf = io.BytesIO()
    torch.save({"obs": torch.zeros(1)}, buf)
    source = zipfile.ZipFile(io.BytesIO(buf.getvalue()))
    with zipfile.ZipFile(path, "w") as out:
        for info in source.infolist():
            data = source.read(info)
            if info.filename.endswith("data.pkl"):  # protocol 2: no frames, patch in place
                at = data.find(b"K\x01", data.find(b"cpu"))
                data = data[:at] + b"J" + numel.to_bytes(4, "little") + data[at + 2 :]
            if compressed and info.filename.endswith("/data/0"):
                member = zipfile.ZipInfo(info.filename)
                member.compress_type = zipfile.ZIP_DEFLATED
                with out.open(member, "w") as f:
                    for _ in range(numel * 4 // (1 << 22)):
                        f.write(bytes(1 << 22))
                continue
            out.writestr(info, data)
    return path


def test_files_declaring_more_than_they_hold_are_refused_before_loading(tmp_path, capsys, monkeypatch):
    bomb = _hostile_archive(tmp_path / "bomb.pt", 1 << 24, compressed=True)  # 64 MiB in ~70 KB
    assert bomb.stat().st_size < 100_000
    loads = []
    monkeypatch.setattr(torch, "load", lambda *a, **k: loads.append(a))
    code, _, err = run_cli(["--task=maze", f"--source={bomb}", f"--root={tmp_path / 'o'}"], capsys)
    assert code == 2 and "declares 67108864 bytes" in err and "compressed" in err, err
    assert loads == []  # refused from the zip directory, before torch allocated anything

    liar = _hostile_archive(tmp_path / "liar.pt", (1 << 31) - 1, compressed=False)  # 8 GiB declared
    code, _, err = run_cli(["--task=maze", f"--source={liar}", f"--root={tmp_path / 'o'}"], capsys)
    assert code == 2 and str(liar) in err, err
    assert "storage '0' declares 2147483647 elements of 4 bytes but its member holds 4 bytes" in err, err
    assert loads == []  # refused from its pickle's storage record, before torch read anything
    assert not (tmp_path / "o").exists()


def test_source_rejects_recording_options_and_existing_root(tmp_path, capsys):
    src = tmp_path / "f.pt"
    torch.save(original_dict(), src)
    code, _, err = run_cli(["--task=maze", f"--source={src}", "--coverage=0.5"], capsys)
    assert code == 2 and "--coverage apply to recording the scripted expert, not to --source" in err
    root = tmp_path / "ds"
    assert run_cli(["--task=maze", f"--source={src}", f"--root={root}"], capsys)[0] == 0
    code, _, err = run_cli(["--task=maze", f"--source={src}", f"--root={root}"], capsys)
    assert code == 2 and "already exists" in err
    # a bad file with --overwrite leaves the existing dataset untouched
    before = (root / "meta" / "info.json").read_bytes()
    bad = tmp_path / "bad.pt"
    torch.save({**original_dict(), "done": torch.zeros(sum(EPISODE_LENGTHS))}, bad)
    code, _, err = run_cli(["--task=maze", f"--source={bad}", f"--root={root}", "--overwrite=true"], capsys)
    assert code == 2 and (root / "meta" / "info.json").read_bytes() == before


def test_sine_file_with_flat_one_dimensional_tensors(tmp_path, capsys):
    """A float64 Sine file whose 1-D quantities are stored as [N] vectors."""
    g = torch.Generator().manual_seed(1)
    s = torch.rand(30, generator=g, dtype=torch.float64) * 10
    done = torch.zeros(30, dtype=torch.float64)
    done[[9, 29]] = 1.0
    data = {"obs": s, "next_obs": s.roll(-1), "actions": torch.sin(0.2 * torch.pi * s), "done": done}
    src = tmp_path / "sine.pt"
    torch.save(data, src)
    code, _, err = run_cli(["--task=sine", f"--source={src}", f"--root={tmp_path / 'sine'}"], capsys)
    assert code == 0, err
    loaded = load_expert_transitions(tmp_path / "sine", trim_at_success=False)
    assert torch.equal(loaded.obs[:, 0], s.float()) and torch.equal(
        loaded.actions[:, 0], data["actions"].float()
    )
    assert torch.bincount(loaded.episode_index).tolist() == [10, 20]


def _fuzz_inputs():
    """scripts/bench/fuzz_inputs.py, whose archive forger spells out every tensor record."""
    import importlib.util
    import sys

    if "fuzz_inputs" in sys.modules:
        return sys.modules["fuzz_inputs"]
    path = Path(__file__).resolve().parents[1] / "scripts" / "bench" / "fuzz_inputs.py"
    spec = importlib.util.spec_from_file_location("fuzz_inputs", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fuzz_inputs", module)  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return sys.modules["fuzz_inputs"]


def test_views_claiming_more_than_their_storage_are_refused_before_loading(tmp_path, capsys, monkeypatch):
    import os
    import resource
    import subprocess
    import sys

    fuzz = _fuzz_inputs()
    valid = fuzz.archive_of(fuzz.original_arrays(0))
    # The reported file: 2.3 KB whose obs is a [10^9, 6] view of its 144 stored elements (all
    # strides 0), which once loaded made the NaN check allocate 24 GB. In a child process with
    # an 8 GiB address-space limit, so that a regression fails there instead of here.
    expanded = valid.copy()
    expanded.entries["obs"] = fuzz.Tensor("0", 0, (10**9, 6), (0, 0))
    path = fuzz.write_archive(tmp_path / "expanded.pt", expanded)
    assert path.stat().st_size < 4000

    def limit_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))

    repo = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": f"{repo}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "lerobot_drail.scripts.convert",
            "--task=maze",
            f"--source={path}",
            f"--root={tmp_path / 'o'}",
        ],
        env=env,
        capture_output=True,
        text=True,
        preexec_fn=limit_memory,
        timeout=900,
    )
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert proc.returncode == 2 and len(errors) == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert (
        "size (1000000000, 6) and stride (0, 0)" in errors[0] and "more than its storage holds" in errors[0]
    )

    loads = []
    monkeypatch.setattr(torch, "load", lambda *a, **k: loads.append(a))
    cases = {
        "past the end": (
            fuzz.Tensor("0", 140, (24, 6), (6, 1)),
            "reaches element 283, past the storage's end",
        ),
        "overlapping": (
            fuzz.Tensor("0", 0, (139, 6), (1, 1)),
            "has 834 elements, more than its storage holds",
        ),
        "negative stride": (fuzz.Tensor("0", 0, (24, 6), (-6, 1)), "expected non-negative integers"),
        "missing storage": (
            fuzz.Tensor("9", 0, (24, 6), (6, 1)),
            "names storage '9', which it does not hold",
        ),
    }
    for name, (tensor, phrase) in cases.items():
        archive = valid.copy()
        archive.entries["obs"] = tensor
        if name == "missing storage":
            archive.storages["9"] = fuzz.Storage("FloatStorage", b"", 144)
            path = fuzz.write_archive(tmp_path / f"{name}.pt", archive)
            fuzz.write_zip(
                path, [(n, v) for n, v in fuzz.zip_members(path.read_bytes()) if not n.endswith("/9")]
            )
        else:
            path = fuzz.write_archive(tmp_path / f"{name}.pt", archive)
        code, _, err = run_cli(["--task=maze", f"--source={path}", f"--root={tmp_path / 'o'}"], capsys)
        assert code == 2 and phrase in err and str(path) in err, (name, err)
    assert loads == []  # every one refused from its pickle's records, before torch read anything
    assert not (tmp_path / "o").exists()


def test_multi_disk_zips_and_pickle_buffers_are_one_error_line(tmp_path, capsys):
    import struct

    fuzz = _fuzz_inputs()
    # A zip64 locator naming a second disk, then an empty end record: zipfile.is_zipfile raises
    # BadZipFile ("span multiple disks") on it instead of answering False.
    locator = struct.pack("<4sLQL", b"PK\x06\x07", 1, 0, 2)
    end = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, 0, 0, 0, 0, 0)
    multi_disk = tmp_path / "multi_disk.pt"
    multi_disk.write_bytes(locator + end)
    # BYTEARRAY8 allocates the 2^40 bytes it declares before reading them.
    buffers = fuzz.write_archive(
        tmp_path / "bytearray8.pt",
        fuzz.archive_of(fuzz.original_arrays(0)),
        pickled=b"\x80\x05\x96" + (1 << 40).to_bytes(8, "little") + b"." * 16,
    )
    for path, phrase in (
        (multi_disk, "is not a torch archive"),
        (buffers, "its pickle uses protocol-5 buffers"),
    ):
        code, _, err = run_cli(["--task=maze", f"--source={path}", f"--root={tmp_path / 'o'}"], capsys)
        assert code == 2 and err.count("\n") == 1 and phrase in err and str(path) in err, err
    assert not (tmp_path / "o").exists()
