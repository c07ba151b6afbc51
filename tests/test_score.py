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
    against every field (all missed)."""
    odd = "".join(line.replace(",even,", ",odd,") + "\n" for line in TRUTH.splitlines()[1:])
    (tmp_path / "t.csv").write_text(TRUTH + odd)
    (tmp_path / "e.csv").write_text(EXTRACTED)
    sc = score_files(tmp_path / "e.csv", tmp_path / "t.csv")
    assert (sc.n_truth, sc.missed, sc.spurious) == (4, 1, 1)
    (tmp_path / "none.csv").write_text(EXTRACTED.splitlines()[0] + "\n")
    sc = score_files(tmp_path / "none.csv", tmp_path / "t.csv")
    assert (sc.n_truth, sc.missed, sc.n_matched) == (8, 8, 0)
