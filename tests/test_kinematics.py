import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.errors import ConfigError
from vsvision.geometry import rpy_to_matrix
from vsvision.plant.kinematics import Chain, gantry_ik
from vsvision.resources import resource


@pytest.fixture(scope="module")
def chain():
    return Chain(resource("sim", "afma6.urdf"))


def test_chain_structure_and_limits(chain):
    assert [j.name for j in chain.movable] == ["q1", "q2", "q3", "q4", "q5", "q6"]
    assert chain.lower == pytest.approx([-0.75, -0.65, -0.50, -2.73, -0.30, -1.59])
    assert chain.upper == pytest.approx([0.60, 0.67, 0.46, 2.73, 2.48, 1.59])
    assert chain.velocity_limits == pytest.approx([0.2] * 3 + [0.7] * 3)


def test_home_pose_looks_along_world_y_upright(chain):
    t = chain.fk(np.zeros(6))
    assert t[:3, 2] == pytest.approx([0, 1, 0])      # optical axis horizontal, +y
    assert t[:3, 1] == pytest.approx([0, 0, -1])     # image down = world down
    assert t[:3, 3] == pytest.approx([0, 0, 1.0])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.4, 0.4), min_size=6, max_size=6))
def test_ik_inverts_fk(chain, q):
    q = np.array(q)
    assert chain.fk(gantry_ik(chain, chain.fk(q))) == pytest.approx(chain.fk(q), abs=1e-9)


def test_jacobian_matches_finite_differences(chain):
    from scipy.spatial.transform import Rotation

    q = np.array([0.1, -0.2, 0.05, 0.4, 0.2, -0.3])
    t0 = chain.fk(q)
    num = []
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = 1e-6
        t1 = chain.fk(q + dq)
        rot = Rotation.from_matrix(t1[:3, :3] @ t0[:3, :3].T).as_rotvec()
        num.append(np.concatenate([(t1[:3, 3] - t0[:3, 3]) / 1e-6, rot / 1e-6]))
    assert chain.jacobian(q) == pytest.approx(np.array(num).T, abs=1e-5)


def test_rpy_convention():
    r = rpy_to_matrix(np.array([-np.pi / 2, 0, 0]))
    assert r @ [0, 1, 0] == pytest.approx([0, 0, -1])


def test_bad_urdf(tmp_path):
    (tmp_path / "x.urdf").write_text("<robot><joint")
    with pytest.raises(ConfigError, match="x.urdf"):
        Chain(tmp_path / "x.urdf")
