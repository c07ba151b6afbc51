import pytest

from vsvision.errors import InputError
from vsvision.vision.score import score_files

TRUTH = """frame,field,t_s,led_id,u_px,v_px,visible
0,even,0.0,0,10.0,10.0,1
0,even,0.0,1,50.0,10.0,1
0,even,0.0,2,90.0,10.0,0
1,even,0.04,0,11.0,10.0,1
1,even,0.04,1,51.0,10.0,1
"""
EXTRACTED = """frame,field,led_id,u_px,v_px,area_px,peak,quality
0,even,0,10.1,10.0,20,200,ok
0,even,1,49.9,10.2,20,200,ok
0,even,-1,200.0,100.0,20,200,ok
1,even,1,11.0,10.0,20,200,ok
1,even,1,,,,,missing
"""


def test_score_known_case(tmp_path):
    (tmp_path / "t.csv").write_text(TRUTH)
    (tmp_path / "e.csv").write_text(EXTRACTED)
    sc = score_files(tmp_path / "e.csv", tmp_path / "t.csv")
    assert sc.n_truth == 4
    assert sc.n_matched == 2
    assert sc.missed == 1            # LED 1 of frame 1
    assert sc.spurious == 1
    assert sc.label_errors == 1      # LED 0 of frame 1 labelled 1
    assert sc.rms_px == pytest.approx(((0.1**2 + 0.1**2 + 0.2**2) / 2) ** 0.5)
    assert sc.bias_u_px == pytest.approx(0.0)
    assert sc.bias_v_px == pytest.approx(0.1)
    assert sc.max_px == pytest.approx((0.1**2 + 0.2**2) ** 0.5)


def test_score_bad_files(tmp_path):
    (tmp_path / "t.csv").write_text("a,b\n1,2\n")
    (tmp_path / "e.csv").write_text(EXTRACTED)
    with pytest.raises(InputError, match="missing column"):
        score_files(tmp_path / "e.csv", tmp_path / "t.csv")
    with pytest.raises(InputError, match="not found"):
        score_files(tmp_path / "e.csv", tmp_path / "none.csv")
    (tmp_path / "t.csv").write_text(TRUTH.replace("10.0,1\n0,even,0.0,1", "x,1\n0,even,0.0,1"))
    with pytest.raises(InputError, match="bad value 'x'"):
        score_files(tmp_path / "e.csv", tmp_path / "t.csv")


def test_score_counts_only_the_fields_extracted(tmp_path):
    """An extraction of the even fields is scored against the even fields; an empty one
    matches nothing: an error, not a score of NaN."""
    odd = "".join(line.replace(",even,", ",odd,") + "\n" for line in TRUTH.splitlines()[1:])
    (tmp_path / "t.csv").write_text(TRUTH + odd)
    (tmp_path / "e.csv").write_text(EXTRACTED)
    sc = score_files(tmp_path / "e.csv", tmp_path / "t.csv")
    assert (sc.n_truth, sc.missed, sc.spurious) == (4, 1, 1)
    (tmp_path / "none.csv").write_text(EXTRACTED.splitlines()[0] + "\n")
    with pytest.raises(InputError, match="nothing matched: none of the 8 visible LEDs"):
        score_files(tmp_path / "none.csv", tmp_path / "t.csv")


def test_frame_extractions_are_scored_and_empty_scores_are_errors(tmp_path):
    """--field frame extractions are scored in the frame's grid (between the two fields'
    images); a score that matches nothing is an error, not NaN with exit 0."""
    import subprocess
    import sys

    def cli(*a):
        return subprocess.run([sys.executable, "-m", "vsvision", *a], capture_output=True,
                              text=True)

    seq = tmp_path / "seq"
    assert cli("render", "helix", "--out", str(seq), "--frames", "3", "--interlaced",
               "-q").returncode == 0
    assert cli("extract", str(seq), "--field", "frame", "--out", str(tmp_path / "x.csv"),
               "-q").returncode == 0
    header = (tmp_path / "x.csv").read_text().splitlines()[0]
    assert header == "frame,field,t_s,led_id,track_id,u_px,v_px,area_px,peak,quality"
    r = cli("score", str(tmp_path / "x.csv"), str(seq / "truth.csv"), "--json",
            str(tmp_path / "s.json"))
    assert r.returncode == 0, r.stderr
    import json

    s = json.loads((tmp_path / "s.json").read_text())
    assert s["n_truth"] == 12 and s["n_matched"] >= 11 and s["rms_px"] < 0.1
    other = tmp_path / "other"
    assert cli("render", "helix", "--out", str(other), "--frames", "3", "--interlaced", "-q",
               "--set", "start.offset_m=[0.1,0.05]").returncode == 0
    r = cli("score", str(tmp_path / "x.csv"), str(other / "truth.csv"))
    assert r.returncode == 2 and "nothing matched" in r.stderr


def test_a_hand_written_truth_needs_only_frame_id_and_pixels(tmp_path):
    """A recorded sequence's truth, written by hand: no field (whole images), no t_s, no
    visible column (every row visible)."""
    (tmp_path / "e.csv").write_text(
        "frame,field,t_s,led_id,track_id,u_px,v_px,area_px,peak,quality\n"
        "0,frame,0.0,0,0,10.1,20.0,100,200,ok\n0,frame,0.0,1,1,50.0,20.2,100,200,ok\n"
        "1,frame,0.04,0,0,11.0,20.0,100,200,ok\n")
    (tmp_path / "t.csv").write_text("frame,led_id,u_px,v_px\n0,0,10.0,20.0\n0,1,50.0,20.0\n"
                                    "1,0,11.0,20.0\n1,1,51.0,20.0\n")
    sc = score_files(tmp_path / "e.csv", tmp_path / "t.csv")
    assert (sc.n_truth, sc.n_matched, sc.missed, sc.spurious) == (4, 3, 1, 0)
    assert sc.rms_px == pytest.approx(((0.1**2 + 0.2**2) / 3) ** 0.5)
