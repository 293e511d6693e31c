import numpy as np
import pytest

from sim.dataset import DataSetError, load_dataset
from sim.ndi import import_ndi
from study.cli import main

HEADER = ("Frame#,Port,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Port,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error")
MISSING = "-3.7e+28"


def row(frame, q, t, err, second=(1, 0, 0, 0, 0, 0, -1000, 0.1)):
    tool1 = ",".join(map(str, [*q, *t, err]))
    tool2 = ",".join(map(str, second))
    return f"{frame},1,OK,{tool1},2,OK,{tool2}"


@pytest.fixture
def files(tmp_path):
    rng = np.random.default_rng(0)
    lines = [HEADER]
    for frame in range(1, 9):
        q = rng.normal(size=4)
        q = np.round(q / np.linalg.norm(q), 4)
        lines.append(row(frame, q, rng.normal(size=3) * 100, 0.2 + 0.02 * frame))
    lines.append(f"9,1,MISSING,{','.join([MISSING] * 8)},2,OK,1,0,0,0,0,0,-1000,0.1")
    tracker = tmp_path / "ndi.csv"
    tracker.write_text("\n".join(lines) + "\n")
    encoders = tmp_path / "enc.csv"
    enc = ["frame,j1_deg,j2_deg,j4_deg,j5_deg"] + [
        f"{f},{f * 1.5},{-f},{2 * f},{0.5 * f}" for f in range(1, 10) if f != 4]
    encoders.write_text("\n".join(enc) + "\n")
    return tracker, encoders


def test_import_skips_missing_frames_and_frames_without_encoders(files, tmp_path):
    tracker, encoders = files
    data, report = import_ndi(tracker, encoders)
    assert report.kept == 7
    assert report.skipped == {"transform missing": 1, "no encoder reading for the frame": 1}
    assert data.poses["id"].tolist() == [1, 2, 3, 5, 6, 7, 8]
    assert np.allclose(np.linalg.norm(data.poses[["q0", "qx", "qy", "qz"]], axis=1), 1)
    assert data.poses.loc[0, "j1_deg"] == 1.5
    _, cut = import_ndi(tracker, encoders, cutoff_mm=0.33)
    assert cut.skipped["fit error above the cut-off"] == 2
    second, _ = import_ndi(tracker, encoders, tool=2)
    assert np.allclose(second.poses["tz_mm"], -1000)


def test_cli_import_then_load(files, tmp_path, capsys):
    tracker, encoders = files
    out = tmp_path / "ds"
    assert main(["import-ndi", str(tracker), str(encoders), "--out", str(out)]) == 0
    assert "imported 7 poses" in capsys.readouterr().out
    data = load_dataset(out)
    assert len(data.poses) == 7 and data.truth is None and data.verification is None


def test_wrong_column_count_and_bad_values_are_named(files, tmp_path):
    tracker, encoders = files
    lines = tracker.read_text().splitlines()
    lines[3] = lines[3] + ",extra"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataSetError, match=r"bad.csv, row 4: 22 columns, the header has 21"):
        import_ndi(bad, encoders)
    lines = tracker.read_text().splitlines()
    parts = lines[2].split(",")
    parts[7] = "12x"
    lines[2] = ",".join(parts)
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataSetError, match=r"row 3, column Tx: '12x' is not a number"):
        import_ndi(bad, encoders)
    with pytest.raises(DataSetError, match="tool 3 requested"):
        import_ndi(tracker, encoders, tool=3)
    enc_bad = tmp_path / "enc_bad.csv"
    enc_bad.write_text("frame,j1_deg,j2_deg,j4_deg\n1,2,3,4\n")
    with pytest.raises(DataSetError, match=r"missing column\(s\) \['j5_deg'\]"):
        import_ndi(tracker, enc_bad)
    assert main(["import-ndi", str(bad), str(encoders), "--out", str(tmp_path / "x")]) == 2


def test_import_into_the_folder_of_its_inputs_keeps_them(files, tmp_path, capsys):
    """import-ndi --out the folder holding its own inputs deleted them (with --force)."""
    tracker, encoders = files
    before = {p.name: p.read_bytes() for p in (tracker, encoders)}
    assert main(["import-ndi", str(tracker), str(encoders), "--out", str(tmp_path),
                 "--force"]) == 0
    assert {p.name: p.read_bytes() for p in (tracker, encoders)} == before
    assert load_dataset(tmp_path).poses.shape[0] == 7
