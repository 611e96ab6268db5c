"""Robot loaders: URDF (against the file's own XML and Pinocchio's parser), DH TOML (standard and
modified, against textbook DH products and equivalent URDFs), parameter overrides and payloads,
model warnings and every kind of bad robot file."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import assert_one_line_input_error, sample_robots
from oracle import pin_configuration, pin_velocity_index, pinocchio_urdf, record
from rnecli.dynamics import body_poses, expand_mimic, inverse_dynamics
from rnecli.errors import InputError, UnsupportedModelError
from rnecli.joints import MOVING_TYPES, of_type
from rnecli.loaders import load_robot
from rnecli.model import JointSpec, LinkSpec, RobotDescription, build_model

# Two descriptions of one robot are the same arithmetic in a different order: τ agrees to rounding
# of the largest term (~1e-14 relative); the URDF side has origins written with repr() (exact) and
# rpy angles recovered by atan2 (a few ulps), so 1e-11 relative is a tight but safe bound.
SAME_ROBOT_TOL = 1e-11


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def rel_dev(a, b):
    return float(np.max(np.abs(a - b) / (1 + np.abs(b))))


def random_states(rng, T, n):
    return rng.normal(size=(T, n)), rng.normal(size=(T, n)) * 2, rng.normal(size=(T, n)) * 2


# ----- URDF ------------------------------------------------------------------------------------------

SMALL_URDF = """<?xml version="1.0"?>
<robot name="small">
  <link name="base"/>
  <!-- joints listed child-first: the model keeps the file's order, not the tree's -->
  <joint name="elbow" type="prismatic">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.5" rpy="0.1 0.2 0.3"/><axis xyz="0 0 2"/>
    <limit lower="-0.1" upper="0.3" effort="200" velocity="0.5"/>
    <dynamics damping="3.5" friction="1.25"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="2.5" effort="80" velocity="2.0"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="wrist" type="continuous">
    <parent link="fore"/><child link="hand"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="6"/>
  </joint>
  <joint name="finger" type="revolute">
    <parent link="hand"/><child link="finger_link"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/>
    <mimic joint="wrist" multiplier="-0.5" offset="0.25"/>
  </joint>
  <link name="upper">
    <inertial><origin xyz="0 0 0.25" rpy="0 0 0"/><mass value="2"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="fore">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="hand"/>
  <link name="finger_link">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
</robot>
"""


def test_urdf_fields(tmp_path):
    model = load_robot(write(tmp_path, "small.urdf", SMALL_URDF))
    assert model.joint_names == ("elbow", "shoulder", "wrist", "finger")  # the URDF's order
    assert model.joint_kinds == ("prismatic", "revolute", "continuous", "revolute")
    assert model.independent_names == ("elbow", "shoulder", "wrist")
    assert model.base_link == "base"
    np.testing.assert_array_equal(model.damping, [3.5, 0.5, 0.0, 0.0])
    np.testing.assert_array_equal(model.friction, [1.25, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(model.lower, [-0.1, -1.5, -np.inf, 0.0])
    np.testing.assert_array_equal(model.upper, [0.3, 2.5, np.inf, 1.0])  # continuous: no position limit
    np.testing.assert_array_equal(model.effort_limit, [200, 80, 10, 1])
    np.testing.assert_array_equal(model.velocity_limit, [0.5, 2.0, 6.0, 1.0])
    np.testing.assert_array_equal(model.axis[0], [0, 0, 1])  # normalised
    # URDF rpy = roll, pitch, yaw about the fixed x, y, z axes: R = Rz(yaw) Ry(pitch) Rx(roll).
    r, p, y = 0.1, 0.2, 0.3
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(model.joint_rotation[0], Rz @ Ry @ Rx, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(model.joint_translation[0], [0, 0, 0.5])
    np.testing.assert_array_equal(model.axis[3], [1, 0, 0])  # URDF default axis
    assert model.mimic_master[3] == 2 and model.mimic_multiplier[3] == -0.5 and model.mimic_offset[3] == 0.25
    # A link without <inertial> is massless: "hand" adds nothing to the wrist's body.
    assert model.mass[2] == 0.0 and np.all(model.inertia[2] == 0.0)
    assert model.total_mass == pytest.approx(3.1, abs=1e-15)
    np.testing.assert_allclose(model.com[1], [0, 0, 0.25])
    assert any("wrist" in w and "no positive mass" in w for w in model.warnings)


def xml_joints(path):
    root = ET.parse(path).getroot()
    return [j for j in root.findall("joint")]


@pytest.mark.parametrize("path", sample_robots(".urdf"), ids=lambda p: p.name)
def test_sample_urdf_order_masses_and_limits_match_the_xml(path):
    """Joint order = the URDF's actuated-joint order; masses, limits and <dynamics> as written."""
    model = load_robot(path)
    joints = [j for j in xml_joints(path) if j.get("type") != "fixed"]
    assert model.joint_names == tuple(j.get("name") for j in joints)
    root = ET.parse(path).getroot()
    masses = [float(m.get("value")) for m in root.iter("mass")]
    assert model.total_mass == pytest.approx(sum(masses), rel=1e-14)
    for i, joint in enumerate(joints):
        dynamics, limit = joint.find("dynamics"), joint.find("limit")
        assert model.damping[i] == float(dynamics.get("damping", 0)) if dynamics is not None else 0.0
        assert model.friction[i] == float(dynamics.get("friction", 0)) if dynamics is not None else 0.0
        if limit is not None:
            assert model.effort_limit[i] == float(limit.get("effort"))
            assert model.velocity_limit[i] == float(limit.get("velocity"))
            if joint.get("type") != "continuous":
                assert (model.lower[i], model.upper[i]) == (float(limit.get("lower")), float(limit.get("upper")))
            else:
                assert (model.lower[i], model.upper[i]) == (-np.inf, np.inf)


@pytest.mark.parametrize("path", sample_robots(".urdf"), ids=lambda p: p.name)
def test_sample_urdf_kinematics_against_pinocchio(path):
    """Every link frame's world pose agrees with Pinocchio's URDF parser (its frames)."""
    pin = pytest.importorskip("pinocchio")
    model = load_robot(path)
    pm, data = pinocchio_urdf(path)
    rng = np.random.default_rng(9)
    q = rng.normal(size=(5, model.n_joints))
    R_body, p_body = body_poses(model, q)
    for t in range(q.shape[0]):
        pin.framesForwardKinematics(pm, data, pin_configuration(pm, model.joint_names, q[t]))
        for link, frame in model.frames.items():
            if frame.body < 0:
                R, p = frame.rotation, frame.translation
            else:
                R = R_body[t, frame.body] @ frame.rotation
                p = p_body[t, frame.body] + R_body[t, frame.body] @ frame.translation
            reference = data.oMf[pm.getFrameId(link)]
            np.testing.assert_allclose(R, reference.rotation, rtol=0, atol=1e-13)
            np.testing.assert_allclose(p, reference.translation, rtol=0, atol=1e-13)


def urdf_with_joint(joint_xml, extra_links=""):
    return f"""<robot name="r"><link name="base"/><link name="b">
<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
{extra_links}{joint_xml}</robot>"""


@pytest.mark.parametrize("kind", ["planar"])  # floating from the root frees the base: test_floating_base.py
def test_floating_and_planar_joints_not_supported_yet(tmp_path, kind):
    path = write(tmp_path, "f.urdf", urdf_with_joint(
        f'<joint name="free" type="{kind}"><parent link="base"/><child link="b"/></joint>'))
    with pytest.raises(UnsupportedModelError) as info:
        load_robot(path)
    message = str(info.value)
    assert message.startswith(f"{path}: joint 'free': ") and "not supported yet" in message and kind in message
    assert "\n" not in message


@pytest.mark.parametrize("urdf_type", MOVING_TYPES)
def test_every_registered_joint_type_loads_from_urdf(tmp_path, urdf_type):
    """Each URDF type of the joint-kind registry (rnecli.joints) is accepted with no loader edit,
    means its kind, and has the kind's units and position limits (continuous: none)."""
    path = write(tmp_path, "k.urdf", urdf_with_joint(
        f'<joint name="j" type="{urdf_type}"><parent link="base"/><child link="b"/><axis xyz="0 1 0"/>'
        '<limit lower="-1" upper="2" effort="5" velocity="3"/></joint>'))
    model = load_robot(path)
    kind = of_type(urdf_type)
    assert model.joint_kinds == (urdf_type,) and model.kinds == (kind,)
    assert model.is_prismatic[0] == kind.linear
    unlimited = urdf_type in kind.unlimited_types
    assert (model.lower[0], model.upper[0]) == ((-np.inf, np.inf) if unlimited else (-1.0, 2.0))
    assert (model.effort_limit[0], model.velocity_limit[0]) == (5.0, 3.0)


REVOLUTE = '<joint name="j" type="revolute"><parent link="base"/><child link="b"/>{}</joint>'
BAD_URDFS = {
    "not xml": ("<robot><link name='a'>", "malformed XML"),
    "not a robot": ("<model/>", "expected a URDF <robot> root element"),
    "bad limit": (urdf_with_joint(REVOLUTE.format('<limit lower="a" upper="1" effort="1" velocity="1"/>')),
                  "joint 'j' <limit lower>: expected a number, got 'a'"),
    "nan limit": (urdf_with_joint(REVOLUTE.format('<limit lower="nan" upper="1" effort="1" velocity="1"/>')),
                  "joint 'j' <limit lower>: expected a number"),
    "short axis": (urdf_with_joint(REVOLUTE.format('<axis xyz="0 0"/>')), "joint 'j' <axis xyz>: expected 3 numbers"),
    "nan origin": (urdf_with_joint(REVOLUTE.format('<origin xyz="0 nan 0"/>')),
                   "joint 'j' <origin xyz>: expected 3 finite numbers"),
    "bad rpy": (urdf_with_joint(REVOLUTE.format('<origin rpy="0 0 x"/>')), "joint 'j' <origin rpy>"),
    "inf damping": (urdf_with_joint(REVOLUTE.format('<dynamics damping="inf"/>')),
                    "joint 'j' <dynamics damping>: expected a finite number"),
    "bad mimic": (urdf_with_joint(REVOLUTE.format('<mimic joint="k" multiplier="two"/>')),
                  "joint 'j' <mimic multiplier>"),
    "mimic unknown": (urdf_with_joint(REVOLUTE.format('<mimic joint="k"/>')),
                      "mimics 'k', which is not a moving joint"),
    "no type": (urdf_with_joint('<joint name="j"><parent link="base"/><child link="b"/></joint>'),
                "joint 'j': missing attribute 'type'"),
    "no child": (urdf_with_joint('<joint name="j" type="fixed"><parent link="base"/></joint>'),
                 "joint 'j': expected a <child"),
    "unknown type": (urdf_with_joint('<joint name="j" type="hinge"><parent link="base"/><child link="b"/></joint>'),
                     "joint 'j': unknown joint type 'hinge' (expected revolute, continuous, prismatic or fixed)"),
    "undefined link": (urdf_with_joint('<joint name="j" type="fixed"><parent link="base"/><child link="c"/></joint>'),
                       "joint 'j': child link 'c' is not defined"),
    "bad mass": ('<robot name="r"><link name="a"><inertial><mass value="heavy"/></inertial></link></robot>',
                 "link 'a' <inertial> <mass value>: expected a number, got 'heavy'"),
    "missing ixx": ('<robot name="r"><link name="a"><inertial><mass value="1"/>'
                    '<inertia ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>',
                    "link 'a' <inertial> <inertia>: missing attribute 'ixx'"),
    "two roots": ('<robot name="r"><link name="a"/><link name="b"/></robot>', "expected exactly one root link"),
    "two parents": (urdf_with_joint('<joint name="j" type="fixed"><parent link="base"/><child link="b"/></joint>'
                                    '<joint name="k" type="fixed"><parent link="c"/><child link="b"/></joint>',
                                    '<link name="c"/>'), "not a tree"),
}


@pytest.mark.parametrize("case", BAD_URDFS, ids=str)
def test_malformed_urdf_is_one_clear_input_error(tmp_path, case):
    text, expected = BAD_URDFS[case]
    path = write(tmp_path, "bad.urdf", text)
    assert_one_line_input_error(lambda: load_robot(path), path, expected)


def test_missing_and_unknown_robot_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_robot(tmp_path / "nothing.urdf")
    with pytest.raises(InputError, match=r"unknown robot file type '\.sdf'"):
        load_robot(write(tmp_path, "r.sdf", "<sdf/>"))
    # Issue 14 made .xacro a robot file (expanded, see tests/test_xacro.py): an unusable one is refused
    # naming the .xacro, not a temporary expansion.
    with pytest.raises(InputError, match=r"r\.urdf\.xacro \(expanded by xacro\): <robot>: missing attribute 'name'"):
        load_robot(write(tmp_path, "r.urdf.xacro", "<robot/>"))


# ----- model sanity warnings --------------------------------------------------------------------------


def one_joint(link: LinkSpec, **joint):
    spec = dict(name="j", kind="revolute", parent="base", child=link.name, axis=(0, 0, 1))
    spec.update(joint)
    return build_model(RobotDescription("w", [LinkSpec("base"), link], [JointSpec(**spec)], "w.urdf"))


GOOD_INERTIA = np.diag([0.1, 0.12, 0.15])


@pytest.mark.parametrize("link, joint, expected", [
    (LinkSpec("b", 0.0), {}, "joint 'j': the body it moves (link 'b') has no positive mass"),
    (LinkSpec("b", -1.0, inertia=GOOD_INERTIA), {}, "link 'b': negative mass -1 kg"),
    (LinkSpec("b", 1.0, inertia=np.diag([0.1, -0.1, 0.1])), {}, "link 'b': inertia tensor is not positive definite"),
    (LinkSpec("b", 1.0, inertia=np.diag([0.1, 0.1, 0.3])), {}, "violate the triangle inequality"),
    (LinkSpec("b", 1.0, inertia=np.array([[0.1, 0.01, 0], [0.02, 0.1, 0], [0, 0, 0.1]])), {}, "not symmetric"),
    (LinkSpec("b", 1.0, inertia=GOOD_INERTIA), {"effort": 0.0}, "joint 'j': effort limit is 0"),
    (LinkSpec("b", 1.0, inertia=GOOD_INERTIA), {"velocity": 0.0}, "joint 'j': velocity limit is 0"),
])
def test_model_warnings(link, joint, expected):
    model = one_joint(link, **joint)
    assert any(expected in w for w in model.warnings), model.warnings


def test_sound_model_has_no_warnings():
    assert one_joint(LinkSpec("b", 1.0, inertia=GOOD_INERTIA), effort=10.0, velocity=1.0).warnings == ()


def test_puma_published_flaws_are_warned_about(sample_data):
    for name in ("puma560.toml", "puma560.urdf"):
        warnings = load_robot(sample_data / name).warnings
        assert any("j1" in w and "no positive mass" in w for w in warnings)
        assert any("triangle inequality" in w for w in warnings)
    # DH link 1 is merged into the massless frame j1 moves: the warning names the link the file gave
    assert "joint 'j1': the body it moves (link 'j1_frame', with fixed link(s) 'link1' merged in) has no " \
           "positive mass" in load_robot(sample_data / "puma560.toml").warnings


# ----- DH TOML -----------------------------------------------------------------------------------------


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x=0.0, y=0.0, z=0.0):
    out = np.eye(4)
    out[:3, 3] = x, y, z
    return out


def dh_transform(row, q, convention):
    """The textbook link transform ⁱ⁻¹Tᵢ (Spong for standard, Craig for modified)."""
    prismatic = row.get("type") == "prismatic"
    theta = row.get("theta", 0.0) if prismatic else q + row.get("offset", 0.0)
    d = row.get("d", 0.0) + (q + row.get("offset", 0.0) if prismatic else 0.0)
    a, alpha = row.get("a", 0.0), row.get("alpha", 0.0)
    if convention == "standard":
        return rot_z(theta) @ trans(z=d) @ trans(x=a) @ rot_x(alpha)
    return rot_x(alpha) @ trans(x=a) @ rot_z(theta) @ trans(z=d)


def toml_value(v):
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    return repr(float(v))


def dh_toml(rows, convention):
    lines = ['name = "dh_test"', f'convention = "{convention}"']
    for row in rows:
        lines.append("[[joint]]")
        lines += [f"{k} = {toml_value(v)}" for k, v in row.items()]
    return "\n".join(lines) + "\n"


def rpy(R):
    """URDF rpy of a rotation R = Rz(y) Ry(p) Rx(r) (no gimbal lock in these tests)."""
    assert abs(R[2, 0]) < 0.999
    return np.arctan2(R[2, 1], R[2, 2]), np.arcsin(-R[2, 0]), np.arctan2(R[1, 0], R[0, 0])


def origin_xml(T):
    return (f'<origin xyz="{" ".join(repr(float(x)) for x in T[:3, 3])}" '
            f'rpy="{" ".join(repr(float(x)) for x in rpy(T[:3, :3]))}"/>')


def inertia_xml(values):
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    return "<inertia " + " ".join(f'{n}="{v!r}"' for n, v in zip(names, map(float, values))) + "/>"


def dh_as_urdf(rows, convention):
    """The same robot as a URDF, built here: in the modified convention link i is DH frame i; in the
    standard one link i is DH frame i−1 turned by joint i, and the link's inertial origin is the
    fixed tail Tz(d)Tx(a)Rx(α) (prismatic: Tx(a)Rx(α)) up to DH frame i."""
    parts = ['<robot name="dh_test">', '<link name="link0"/>']
    tail_prev = np.eye(4)
    for i, row in enumerate(rows, start=1):
        prismatic = row.get("type") == "prismatic"
        a, alpha, d, offset = (row.get(k, 0.0) for k in ("a", "alpha", "d", "offset"))
        theta = row.get("theta", 0.0)
        if convention == "modified":
            origin = (rot_x(alpha) @ trans(x=a) @ rot_z(theta) @ trans(z=d + offset) if prismatic
                      else rot_x(alpha) @ trans(x=a) @ trans(z=d) @ rot_z(offset))
            inertial = trans(*row["com"])
        else:
            origin = tail_prev @ (rot_z(theta) @ trans(z=d + offset) if prismatic else rot_z(offset))
            tail = trans(x=a) @ rot_x(alpha) if prismatic else trans(z=d) @ trans(x=a) @ rot_x(alpha)
            inertial = tail @ trans(*row["com"])
            tail_prev = tail
        parts.append(f'<link name="link{i}"><inertial>{origin_xml(inertial)}<mass value="{row["mass"]!r}"/>'
                     f'{inertia_xml(row["inertia"])}</inertial></link>')
        parts.append(f'<joint name="{row["name"]}" type="{row.get("type", "revolute")}">'
                     f'<parent link="link{i - 1}"/><child link="link{i}"/>{origin_xml(origin)}<axis xyz="0 0 1"/>'
                     f'<dynamics damping="{row.get("damping", 0.0)!r}" friction="{row.get("friction", 0.0)!r}"/>'
                     f'</joint>')
    parts.append("</robot>")
    return "\n".join(parts)


def dh_rows(rng):
    """A 5-joint robot, revolute and prismatic, with every DH parameter non-zero somewhere."""
    rows = []
    for k, kind in enumerate(["revolute", "prismatic", "revolute", "revolute", "prismatic"], start=1):
        mass = float(rng.uniform(0.5, 4))
        principal = np.sort(rng.uniform(0.01, 0.1, 3))
        principal[2] = min(principal[2], principal[0] + principal[1])
        row = {"name": f"q{k}", "type": kind, "a": float(rng.uniform(-0.4, 0.4)),
               "alpha": float(rng.uniform(-1.2, 1.2)), "d": float(rng.uniform(-0.3, 0.3)),
               "offset": float(rng.uniform(-0.5, 0.5)), "mass": mass,
               "com": rng.normal(size=3) * 0.1,
               "inertia": [principal[0], 0.001, -0.002, principal[1], 0.0015, principal[2]],
               "damping": float(rng.uniform(0, 2)), "friction": float(rng.uniform(0, 1))}
        if kind == "prismatic":
            row["theta"] = float(rng.uniform(-0.5, 0.5))
        rows.append(row)
    return rows


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_dh_kinematics_is_the_textbook_product(tmp_path, convention):
    """The last DH frame's world pose = Π ⁱ⁻¹Tᵢ(qᵢ), the textbook matrices multiplied out here."""
    rng = np.random.default_rng(31)
    rows = dh_rows(rng)
    model = load_robot(write(tmp_path, "r.toml", dh_toml(rows, convention)))
    assert model.joint_names == tuple(r["name"] for r in rows)
    assert model.joint_kinds == tuple(r["type"] for r in rows)
    q = rng.normal(size=(6, len(rows)))
    R_body, p_body = body_poses(model, q)
    frame = model.frames[f"link{len(rows)}"]
    for t in range(q.shape[0]):
        expected = np.eye(4)
        for row, value in zip(rows, q[t]):
            expected = expected @ dh_transform(row, value, convention)
        R = R_body[t, frame.body] @ frame.rotation
        p = p_body[t, frame.body] + R_body[t, frame.body] @ frame.translation
        np.testing.assert_allclose(R, expected[:3, :3], rtol=0, atol=1e-14)
        np.testing.assert_allclose(p, expected[:3, 3], rtol=0, atol=1e-14)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_dh_toml_and_equivalent_urdf_give_the_same_torques(tmp_path, convention):
    rng = np.random.default_rng(32 if convention == "standard" else 33)
    rows = dh_rows(rng)
    dh = load_robot(write(tmp_path, "r.toml", dh_toml(rows, convention)))
    urdf = load_robot(write(tmp_path, "r.urdf", dh_as_urdf(rows, convention)))
    assert dh.joint_names == urdf.joint_names
    q, qd, qdd = random_states(rng, 100, len(rows))
    a = inverse_dynamics(dh, q, qd, qdd, wrenches=True)
    b = inverse_dynamics(urdf, q, qd, qdd, wrenches=True)
    assert rel_dev(a.tau, b.tau) <= SAME_ROBOT_TOL
    # Body frames differ between the two descriptions in the standard convention (frame i−1 turned
    # vs DH frame i), so wrenches are compared in the modified one only, where they coincide.
    if convention == "modified":
        assert rel_dev(a.joint_force, b.joint_force) <= SAME_ROBOT_TOL
        assert rel_dev(a.joint_moment, b.joint_moment) <= SAME_ROBOT_TOL


def test_puma_dh_and_urdf_give_the_same_torques(sample_data):
    """The same PUMA 560 described both ways (friction on: both carry damping and Coulomb friction)."""
    dh = load_robot(sample_data / "puma560.toml")
    urdf = load_robot(sample_data / "puma560.urdf")
    assert dh.joint_names == urdf.joint_names
    np.testing.assert_array_equal(dh.damping, urdf.damping)
    np.testing.assert_array_equal(dh.friction, urdf.friction)
    rng = np.random.default_rng(34)
    q, qd, qdd = random_states(rng, 200, 6)
    tau_dh = inverse_dynamics(dh, q, qd, qdd).tau
    tau_urdf = inverse_dynamics(urdf, q, qd, qdd).tau
    assert record("DH vs URDF (puma560)", tau_dh, tau_urdf) <= SAME_ROBOT_TOL


def test_dh_fields(tmp_path):
    rows = [{"name": "a1", "a": 0.1, "mass": 1.0, "com": [0, 0, 0], "inertia": [0.1, 0, 0, 0.1, 0, 0.1],
             "damping": 0.5, "friction": 0.25, "armature": 0.75, "effort": 12.0, "velocity": 3.0,
             "acceleration": 9.0, "lower": -1.0, "upper": 2.0}]
    model = load_robot(write(tmp_path, "r.toml", dh_toml(rows, "standard")))
    assert model.name == "dh_test" and model.joint_names == ("a1",) and model.joint_kinds == ("revolute",)
    for field, value in [("damping", 0.5), ("friction", 0.25), ("armature", 0.75), ("effort_limit", 12.0),
                         ("velocity_limit", 3.0), ("acceleration_limit", 9.0), ("lower", -1.0), ("upper", 2.0)]:
        assert getattr(model, field)[0] == value, field
    assert set(model.frames) == {"link0", "a1_frame", "link1"}


BAD_TOMLS = {
    "malformed": ("convention = \n", "malformed TOML"),
    "convention": ('convention = "craig"\n[[joint]]\n', "field 'convention': expected 'standard' or 'modified'"),
    "no joints": ('name = "x"\n', "[[joint]]: expected one or more [[joint]] tables"),
    "unknown field": ('[[joint]]\nname = "j1"\nlength = 1.0\n', "[[joint]] #1: unknown field 'length'"),
    "type": ('[[joint]]\nname = "j1"\ntype = "ball"\n', "joint 'j1', field 'type': expected 'revolute' or 'prismatic'"),
    "not a number": ('[[joint]]\nname = "j1"\na = "long"\n', "joint 'j1', field 'a': expected a number, got 'long'"),
    "nan": ('[[joint]]\nname = "j1"\nd = nan\n', "joint 'j1', field 'd': expected a number, got NaN"),
    "inf mass": ('[[joint]]\nname = "j1"\nmass = inf\n', "joint 'j1', field 'mass': expected a finite number"),
    "short com": ('[[joint]]\nname = "j1"\ncom = [0.0, 1.0]\n', "joint 'j1', field 'com': expected a list of 3"),
    "nan inertia": ('[[joint]]\nname = "j1"\ninertia = [1.0, 0.0, 0.0, 1.0, 0.0, nan]\n', "field 'inertia'"),
    "theta on revolute": ('[[joint]]\nname = "j1"\ntheta = 0.1\n', "field 'theta': a revolute joint's θ is q + offset"),
    "twice": ('[[joint]]\nname = "j1"\n[[joint]]\nname = "j1"\n',
              "[[joint]] #2, field 'name': joint 'j1' is already the name of [[joint]] #1"),
}


@pytest.mark.parametrize("case", BAD_TOMLS, ids=str)
def test_bad_dh_toml(tmp_path, case):
    text, expected = BAD_TOMLS[case]
    path = write(tmp_path, "r.toml", text)
    assert_one_line_input_error(lambda: load_robot(path), path, expected)


# ----- parameter overrides and payloads ----------------------------------------------------------------

ARM7_PARAMS = """
acceleration = 7.5
[joint.arm7_joint1]
damping = 0.2
friction = 0.8
armature = 0.05
effort = 50.0
velocity = 1.0
acceleration = 10.0
lower = -1.0
upper = 1.5

[link.arm7_link3]
mass = 2.4
com = [0.01, -0.02, -0.05]
inertia = [0.02, 0.001, 0.0, 0.025, 0.0, 0.01]

[[payload]]
link = "arm7_tcp"
mass = 1.5
offset = [0.0, 0.02, 0.08]
inertia = [0.001, 0.0, 0.0, 0.002, 0.0, 0.0015]

[[payload]]
link = "arm7_link7"
mass = 0.5
"""


def test_params_overrides(tmp_path, sample_data):
    base = load_robot(sample_data / "arm7.urdf")
    model = load_robot(sample_data / "arm7.urdf", write(tmp_path, "p.toml", ARM7_PARAMS))
    assert (model.damping[0], model.friction[0], model.armature[0]) == (0.2, 0.8, 0.05)
    assert (model.effort_limit[0], model.velocity_limit[0], model.acceleration_limit[0]) == (50.0, 1.0, 10.0)
    assert (model.lower[0], model.upper[0]) == (-1.0, 1.5)
    np.testing.assert_array_equal(model.acceleration_limit[1:], 7.5)  # the top-level default
    np.testing.assert_array_equal(model.damping[1:], base.damping[1:])
    assert model.mass[2] == 2.4 and np.all(model.com[2] == [0.01, -0.02, -0.05])
    # Payloads add, never replace: 1.5 kg at the TCP and 0.5 kg on link 7, both on body 7.
    assert model.total_mass == pytest.approx(base.total_mass - base.mass[2] + 2.4 + 2.0, rel=1e-14)
    assert model.mass[6] == pytest.approx(base.mass[6] + 2.0, rel=1e-14)


def test_params_against_pinocchio(tmp_path, sample_data):
    """Overrides and payloads against Pinocchio's URDF model with the same inertias set by hand:
    link 3's inertia replaced, the payloads appended to the bodies of their links' parent joints at
    the links' placements (pin.Model.appendBodyToJoint)."""
    pin = pytest.importorskip("pinocchio")
    path = sample_data / "arm7.urdf"
    model = load_robot(path, write(tmp_path, "p.toml", ARM7_PARAMS))
    pm, _ = pinocchio_urdf(path)
    j3 = pm.getJointId("arm7_joint3")
    pm.inertias[j3] = pin.Inertia(2.4, np.array([0.01, -0.02, -0.05]),
                                  np.array([[0.02, 0.001, 0], [0.001, 0.025, 0], [0, 0, 0.01]]))
    for link, mass, offset, inertia in [("arm7_tcp", 1.5, [0, 0.02, 0.08], np.diag([0.001, 0.002, 0.0015])),
                                        ("arm7_link7", 0.5, [0, 0, 0], np.zeros((3, 3)))]:
        frame = pm.frames[pm.getFrameId(link)]
        pm.appendBodyToJoint(frame.parentJoint, pin.Inertia(mass, np.array(offset, float), inertia), frame.placement)
    pm.armature = np.array([0.05, 0, 0, 0, 0, 0, 0])
    data = pm.createData()
    rng = np.random.default_rng(35)
    q, qd, qdd = random_states(rng, 20, 7)
    index = pin_velocity_index(pm, model.joint_names)
    expected = np.empty_like(q)
    for t in range(20):
        v, a = np.empty(7), np.empty(7)
        v[index], a[index] = qd[t], qdd[t]
        expected[t] = pin.rnea(pm, data, pin_configuration(pm, model.joint_names, q[t]), v, a)[index]
    tau = inverse_dynamics(model, q, qd, qdd, friction=False).tau
    assert record("tau: params + payloads (pinocchio)", tau, expected) <= 1e-9


def test_payload_on_a_base_link_is_carried_by_the_base(tmp_path, sample_data):
    path = sample_data / "arm7.urdf"
    base = load_robot(path)
    model = load_robot(path, write(tmp_path, "p.toml", f'[[payload]]\nlink = "{base.base_link}"\nmass = 3.0\n'))
    assert model.base_mass == base.base_mass + 3.0
    np.testing.assert_array_equal(model.mass, base.mass)


BAD_PARAMS = {
    "unknown joint": ("[joint.nope]\ndamping = 1.0\n", "[joint.nope]: no such moving joint"),
    "fixed joint": ("[joint.arm7_hand_joint]\ndamping = 1.0\n", "[joint.arm7_hand_joint]: no such moving joint"),
    "unknown link": ("[link.nope]\nmass = 1.0\n", "[link.nope]: no such link"),
    "joint field": ("[joint.arm7_joint1]\nstiffness = 1.0\n", "[joint.arm7_joint1], field 'stiffness': unknown"),
    "link field": ("[link.arm7_link1]\nvolume = 1.0\n", "[link.arm7_link1], field 'volume': unknown"),
    "top level": ("gravity = 9.81\n", "'gravity': unknown key"),
    "not a number": ('[joint.arm7_joint1]\ndamping = "high"\n', "field 'damping': expected a number, got 'high'"),
    "inf damping": ("[joint.arm7_joint1]\ndamping = inf\n", "field 'damping': expected a finite number"),
    "negative mass": ("[link.arm7_link1]\nmass = -1.0\n", "field 'mass': expected a mass ≥ 0 kg"),
    "nan com": ("[link.arm7_link1]\ncom = [0.0, nan, 0.0]\n", "field 'com': expected a list of 3 finite numbers"),
    "payload link": ('[[payload]]\nlink = "hand"\nmass = 1.0\n', "[[payload]] #1, field 'link'"),
    "payload mass": ('[[payload]]\nlink = "arm7_tcp"\n', "[[payload]] #1: missing field 'mass'"),
    "payload zero": ('[[payload]]\nlink = "arm7_tcp"\nmass = 0.0\n', "expected a mass > 0 kg"),
    "payload field": ('[[payload]]\nlink = "arm7_tcp"\nmass = 1.0\ncolor = "red"\n', "field 'color': unknown"),
    "malformed": ("[joint.arm7_joint1\n", "malformed TOML"),
}


@pytest.mark.parametrize("case", BAD_PARAMS, ids=str)
def test_bad_params(tmp_path, sample_data, case):
    text, expected = BAD_PARAMS[case]
    path = write(tmp_path, "p.toml", text)
    assert_one_line_input_error(lambda: load_robot(sample_data / "arm7.urdf", path), path, expected)


def test_mimic_expansion_follows_urdf(tmp_path):
    model = load_robot(write(tmp_path, "small.urdf", SMALL_URDF))
    q = np.array([[0.1, 0.2, 0.3]])
    full = expand_mimic(model, q)
    np.testing.assert_array_equal(full[0], [0.1, 0.2, 0.3, -0.5 * 0.3 + 0.25])
    np.testing.assert_array_equal(expand_mimic(model, q, derivative=True)[0], [0.1, 0.2, 0.3, -0.15])


def test_mimic_chains_resolve_to_the_independent_joint():
    """q_c = 2·q_b + 0.1 and q_b = −0.5·q_a + 0.3 give q_c = −q_a + 0.7; a cycle is an error."""
    links = [LinkSpec(n, 1.0, inertia=GOOD_INERTIA) for n in ("base", "la", "lb", "lc")]
    joints = [JointSpec("a", "revolute", "base", "la"),
              JointSpec("c", "revolute", "lb", "lc", mimic=("b", 2.0, 0.1)),
              JointSpec("b", "revolute", "la", "lb", mimic=("a", -0.5, 0.3))]
    model = build_model(RobotDescription("m", links, joints, "m.urdf"))
    assert model.independent_names == ("a",)
    assert model.mimic_master[1] == 0 and model.mimic_multiplier[1] == -1.0
    assert model.mimic_offset[1] == pytest.approx(0.7, abs=1e-15)
    joints[0].mimic = ("c", 1.0, 0.0)
    with pytest.raises(InputError, match="mimic joints form a cycle"):
        build_model(RobotDescription("m", links, joints, "m.urdf"))


def test_urdf_products_of_inertia_may_be_omitted(tmp_path):
    """Omitted ixy/ixz/iyz read as 0 (hand-written files do this); omitted moments are errors."""
    path = write(tmp_path, "r.urdf", '<robot name="r"><link name="a"/><link name="b"><inertial><mass value="2"/>'
                 '<inertia ixx="0.1" iyy="0.2" izz="0.25"/></inertial></link>'
                 '<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>')
    np.testing.assert_array_equal(load_robot(path).inertia[0], np.diag([0.1, 0.2, 0.25]))
