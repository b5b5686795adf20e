import os
import pickle

import pandas as pd
import pytest
import torch

from moiim.run.storage import load_checkpoint, save_checkpoint, write_bytes_atomic, write_csv_atomic


def test_checkpoint_round_trip(tmp_path):
    state = {"w": torch.arange(3.0), "rows": [{"frames": 10, "hv": 0.5}], "rng": torch.random.get_rng_state()}
    save_checkpoint(tmp_path / "ckpt.pt", state)
    loaded = load_checkpoint(tmp_path / "ckpt.pt")
    assert torch.equal(loaded["w"], state["w"]) and loaded["rows"] == state["rows"]
    assert torch.equal(loaded["rng"], state["rng"])


class _Foreign:
    pass


def test_a_file_holding_arbitrary_objects_is_refused(tmp_path):
    # A pickle of an arbitrary class is exactly what weights_only loading must not execute.
    path = tmp_path / "evil.pt"
    torch.save({"x": _Foreign()}, path)
    with pytest.raises(pickle.UnpicklingError):
        load_checkpoint(path)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "metrics.csv"
    write_csv_atomic(path, pd.DataFrame({"a": [1]}))
    with pytest.raises(TypeError):  # the write itself fails, after the temporary file was created
        write_bytes_atomic(path, None)
    assert pd.read_csv(path)["a"].tolist() == [1]
    assert os.listdir(tmp_path) == ["metrics.csv"]
